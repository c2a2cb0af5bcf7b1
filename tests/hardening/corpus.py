"""The bad-input corpus, generated at test time (nothing binary is committed).

`CASES` below is the documentation: every case, what it is, and what camsensor must
answer through the API and through the CLI. The test modules assert these outcomes
with the exact messages (test_bad_input_api.py, test_bad_input_cli.py).

Oracles: images are rendered by camsensor.core.synthetic (known board and pose), so
"good" means a board the detector is known to find; bad files are built byte by byte.
"""

from __future__ import annotations

import io
import struct
import zipfile
from dataclasses import dataclass
from functools import lru_cache, cache

import cv2
import numpy as np

from camsensor import handmade_images
from camsensor.core.board import BoardSpec
from camsensor.core.synthetic import (DEMO_BOARD, default_camera, encode_png, random_poses,
                                      render_board_image)

BOARD = DEMO_BOARD                       # chessboard 9x6 inner corners, 20 mm squares
BOARD_DICT = BOARD.to_dict()
WRONG_BOARD = BoardSpec.chessboard(8, 6, 20.0)
NOT_AN_IMAGE = "not an image (PNG, JPEG, TIFF, BMP or PGM/PPM expected)"
UNREADABLE = "not a readable image (PNG/JPEG/TIFF/BMP expected)"
NO_BOARD = ("no chessboard of 9x6 inner corners found (board not fully in view, blurred, too small or too "
            "oblique?)")


@dataclass(frozen=True)
class Case:
    id: str
    what: str
    api: str        # the expected outcome through the web service
    cli: str        # the expected outcome through `camsensor analyze`


# Where an outcome says "stored, found", the file is a usable image in an unusual encoding.
CASES = [
    Case("zero_byte", "a 0-byte file named .jpg",
         "upload: rejected 'empty file'",
         "per-image reason 'not a readable image (...): the file is empty'"),
    Case("text_as_png", "a text file named notes.png",
         f"upload: rejected '{NOT_AN_IMAGE}' (content sniffed, the name is not trusted)",
         "per-image reason 'not a readable image (PNG/JPEG/TIFF/BMP expected)'"),
    Case("html_as_png", "an HTML page with a script, named cat.png",
         f"upload: rejected '{NOT_AN_IMAGE}' (never served back)", "not applicable (API only)"),
    Case("jpeg_named_png", "a JPEG named .png",
         "upload: stored with format 'jpeg', served as image/jpeg", "used (decoded by content)"),
    Case("truncated_jpeg", "a JPEG cut at 60% of its bytes",
         "upload: rejected 'truncated JPEG: the file ends before the image data does (re-copy or re-export it)' "
         "(was stored, and only the later detection said so)", "the same per-image reason"),
    Case("truncated_png_header", "a PNG cut inside its header",
         "upload: rejected 'damaged PNG file (cannot read the image size from its header)'",
         "the same per-image reason (one header parser for both, core/image_probe.py)"),
    Case("png_bomb", "an 850 KB PNG declaring 30000 x 30000 px (900 MB of pixels, valid zlib stream)",
         "upload: rejected 'image is 30000 x 30000 px (900.0 megapixels), the limit is 50 megapixels "
         "(CAMSENSOR_MAX_IMAGE_MEGAPIXELS)'; nothing is decoded",
         "the same per-image reason; nothing is decoded"),
    Case("png16", "a 16-bit gray PNG of a board", "upload: stored; detection found", "used"),
    Case("rgba", "an RGBA PNG of a board (transparent background)", "upload: stored; detection found", "used"),
    Case("exif_rotated", "a JPEG with EXIF Orientation = 6 (rotate 90 degrees)",
         "upload: stored, 640 x 480 as stored; corners in the stored pixel grid (EXIF orientation is "
         "ignored on purpose: calibration needs the sensor's pixel grid)", "used, the same policy"),
    Case("mixed_resolution", "one 800 x 600 image among 640 x 480 ones",
         "analysis succeeds; the odd image: 'image size 800x600 differs from the other images' 640x480; "
         "calibrate each camera/resolution separately'", "the same per-image reason"),
    Case("name_dotdot", "file name ../../etc/passwd.png (a real PNG)",
         "stored as 'passwd.png' under images/ with a generated name", "not applicable (names come from disk)"),
    Case("name_nul", "file name with a NUL byte, a\\x00b.png",
         "stored as 'ab.png' (control characters removed)", "not applicable (no file system allows NUL)"),
    Case("name_300", "a 300-character file name",
         "stored under a 200-character name ending in '~.png'", "not applicable (file systems stop at 255)"),
    Case("name_unicode", "file name 'камера_标定_📷.png'", "stored with that name", "used, named so"),
    Case("duplicate", "the same bytes twice (in one request and again later)",
         "upload: the second is 'duplicate: same content as ... already in this session'",
         "per-image reason 'same content as <first> (duplicate file)'"),
    Case("no_board", "a gray picture with no board", f"detection not_found '{NO_BOARD}'",
         "the same per-image reason"),
    Case("wrong_grid", "9x6 images in a session declared 8x6",
         "detection not_found 'board found but with a different grid: it has about 9x6 inner corners, not 8x6; "
         "check the board size (...)'; the analysis fails 'the board has about 9x6 inner corners, not 8x6: ...'",
         "the same; exit 2"),
    Case("blurred", "a board blurred with a 12 px Gaussian", f"detection not_found '{NO_BOARD}'",
         "the same per-image reason"),
    Case("too_few_usable", "2 usable images and 1 blank one",
         "analysis failed 'only 2 usable images (need at least 3): ...'", "exit 2, the same message"),
    Case("too_few_included", "2 images in the project", "POST analyses: 409 'only 2 images are included "
         "(need at least 3): ...'", "not applicable"),
    Case("one_pose", "4 images of the board at one pose (different noise)",
         "analysis failed 'all images show the board at the same pose; move or tilt the board between shots'",
         "exit 2, the same message"),
    Case("zip_nested", "a zip with nested folders, a text file, a nested zip, __MACOSX junk",
         "images stored with their folder path as name; the others rejected with a reason",
         "not applicable (the CLI reads folders)"),
    Case("zip_bomb_member", "a 60 KB zip whose member unpacks to 60 MB",
         "rejected 'file is 60 MB, the limit is 50 MB (CAMSENSOR_MAX_UPLOAD_MB)' without unpacking it",
         "not applicable"),
    Case("zip_bomb_total", "a zip of members that together unpack beyond CAMSENSOR_MAX_ZIP_UNPACKED_MB",
         "rejected 'zip unpacks to ..., the limit is ... (CAMSENSOR_MAX_ZIP_UNPACKED_MB)'", "not applicable"),
    Case("zip_bomb_lying", "a zip member whose header declares 1 KB but whose data inflates to 30 MB",
         "rejected 'damaged zip member (...)'; at most the declared size is ever unpacked", "not applicable"),
    Case("zip_slip", "a zip member named ../../evil.png", "stored as 'evil.png' under a generated file name",
         "not applicable"),
    Case("range_negative", "range tag [-10, 60] / label -10-5cm", "422 'range_cm: lo must be greater than 0 cm'",
         "exit 2 'range tag '-10-5cm' cannot be negative: write it like 60-90cm or 0.6-0.9m'"),
    Case("range_reversed", "range tag [90, 60] / label 90-60cm", "422 'range_cm: lo must be smaller than hi'",
         "exit 2 'range '90-60cm': the near limit must be smaller than the far limit'"),
    Case("range_nan", "range tag [NaN, 90] or [60, Infinity] / label nan-90cm",
         "422 'range_cm: lo and hi must be finite numbers'",
         "exit 2 'cannot read range tag 'nan-90cm': write it like 60-90cm or 0.6-0.9m'"),
    Case("range_absurd", "range tag [10, 1e9] cm, [60, 10**400], [1e-300, 1e-299] / label 10-1000000m",
         "422 'range_cm: hi must be at most 100000 cm (1 km)' / '...must be finite numbers' (was a 500) / "
         "'range_cm: lo must be at least 0.1 cm (1 mm)' (was stored, shown as [0.0, 0.0])",
         "exit 2 'range '10-1000000m' is beyond 1000 m; check the unit (cm or m)'"),
    Case("board_one_row", "a board with 1 row of inner corners",
         "422 'board: a board needs at least 2 x 2 inner corners; got 9 x 1'",
         "exit 2 'a board needs at least 2 x 2 inner corners; got 9 x 1'"),
    Case("json_wrong_types", "JSON bodies with wrong types (numbers for strings, strings for lists, ...)",
         "422 naming the field, e.g. 'name: Input should be a valid string'",
         "corners file with wrong types: exit 2 with one line"),
    Case("analysis_options", "range_bins -3 / [0.9, 0.6] / 'many', range_form 'cubic'",
         "422 with the core's reason (these were accepted with 202 and failed later inside the job)",
         "--range-bins: exit 2 with the core's reason, once the pipeline runs (not tested here)"),
    Case("name_windows", "file name C:\\Users\\lab\\..\\shot.png", "stored as 'shot.png'", "not applicable"),
    Case("svg_or_exe", "an SVG with onload=, or random bytes named run.exe",
         f"upload: rejected '{NOT_AN_IMAGE}'", "not applicable"),
    # --- second round ---------------------------------------------------------------
    Case("png_zero_padded", "a PNG signature followed by megabytes of zeros (alone, or 20 of them in a 1 MB zip)",
         "upload: rejected 'damaged PNG file (cannot read the image size from its header)'; in a zip each member "
         "'zip member unpacks to ... (... x), the limit is 100 x (CAMSENSOR_MAX_ZIP_RATIO)'; nothing stored (a "
         "0.96 MB zip stored 981 MB)", f"per-image reason '{UNREADABLE}'"),
    Case("png_trailing_zeros", "a valid VGA PNG followed by 6 MB of zeros",
         "upload: rejected 'file is 6.1 MB, more than a 640 x 480 px image needs (4.9 MB at most): it carries "
         "padding or other data; re-export it'", "used (the decoder ignores what follows the image)"),
    Case("truncated_png_data", "a PNG cut after 300 bytes (header intact, pixel data cut)",
         "upload: rejected 'truncated PNG file: it ends before its image data does (re-copy or re-export it)' "
         "(was stored; only the later detection said it was damaged)",
         f"per-image reason '{UNREADABLE}: the PNG data is damaged or truncated'"),
    Case("decode_memory_bomb", "a 7000 x 7000 16-bit RGBA PNG (49 MP, under the pixel limit; 392 MB decoded)",
         "upload: rejected 'image is 7000 x 7000 px 16-bit RGBA: 374 MB decoded, the limit is 256 MB "
         "(CAMSENSOR_MAX_DECODE_MB); ...' from its header, nothing inflated (a worker peaked at 1.48 GB)",
         "the same per-image reason (the limit is this machine's default) from its header, before OpenCV "
         "decodes it"),
    Case("project_quota", "uploads beyond CAMSENSOR_PROJECT_QUOTA_MB",
         "upload: the file over it rejected 'project N would hold ... MB of images, the quota is ... MB "
         "(CAMSENSOR_PROJECT_QUOTA_MB); ...'; every answer says used_bytes and quota_bytes", "not applicable"),
    Case("empty_zip", "a zip with no members, or only folders (and __MACOSX junk)",
         "upload: one line, rejected 'the zip holds no files (nothing|folders only); put the images in it' (was "
         "an empty results list)", "not applicable"),
    Case("zip_bad_utf8_name", "a zip whose member name is flagged UTF-8 but is not",
         "upload: rejected 'damaged zip file (cannot read its table of contents)' (was a 500)", "not applicable"),
    Case("lone_surrogate", 'a lone surrogate "\ud800" (valid JSON) in a project name, notes or a session label',
         "422 'name: is not valid Unicode text: it holds a lone surrogate U+D800 at position 2 (...)' (was a 500 "
         "from sqlite and a dropped connection)",
         "a label that is not UTF-8 on the command line: exit 2 'session label ... is not valid Unicode text ...'"),
    Case("names_spoofing", "U+202E (right-to-left override), zero-width-only names, ESC, BEL, CR/LF in names",
         "project names, session labels: 422 naming the character ('name: must not contain a bidirectional "
         "control: U+202E (right-to-left override) at position 6 ...'), zero-width-only: 422 'shows nothing'; "
         "notes: the same, tabs and line breaks kept; uploaded file names and zip members: those characters "
         "removed ('\u202egnp.thgie' is stored as 'gnp.thgie', not shown as 'eight.png')",
         "session labels: exit 2 with the same reason; image file names: the characters removed"),
    Case("session_deleted_during_upload", "DELETE of a session while an upload to it is being stored",
         "the upload answers 404 'session N not found: it was deleted during this upload, and nothing of the "
         "upload is kept' (was a 500 IntegrityError); no file without a row", "not applicable"),
    Case("json_body_huge", "a 200 MB JSON body (or any non-upload body over CAMSENSOR_MAX_JSON_MB)",
         "413 'the request body is 200.0 MB, the limit is 1 MB (CAMSENSOR_MAX_JSON_MB); ...' before reading it "
         "(server RSS went 160 -> 749 MB)", "not applicable"),
    Case("upload_file_over_limit", "one image over CAMSENSOR_MAX_UPLOAD_MB in an upload (a 748 MB file was read "
         "to its end, 78 s, before its rejection)",
         "413 'file ... is larger than 50 MB, the limit (CAMSENSOR_MAX_UPLOAD_MB); the upload stopped there "
         "without reading the rest: ...'", "not applicable"),
    Case("multipart_header_flood", "a multipart part with 18 KB of headers (or one 100 KB header line)",
         "422 'a part of the upload has more than 16 KB of headers; ...' / '... (Maximum header size exceeded)'",
         "not applicable"),
    Case("event_streams_flood", "more open /events streams than CAMSENSOR_MAX_EVENT_STREAMS(_PER_CLIENT)",
         "429 with the limit and the setting; all streams share one poller (one query per tick)",
         "not applicable"),
    Case("head_requests", "HEAD on /, the dashboard routes, /api/images/{id}/file, any GET route",
         "the GET's status and headers, no body (was 405)", "not applicable"),
    Case("board_unknown_key", "a board with a misspelt key, {..., 'colls': 9}",
         "422 'board: unknown key 'colls'; a board has type, cols, rows, square_mm, marker_mm, dictionary, "
         "squares_x, squares_y' (was silently dropped)", "not applicable (--board is a spec string)"),
    Case("disk_full", "the data dir's disk fills up during uploads",
         "507 'the server cannot store the upload (No space left on device | database or disk is full); ...' "
         "(the database error was a 500); the server stays up and keeps serving reads", "not applicable"),

    # --- third round ---------------------------------------------------------------
    Case("os2_bmp", "an OS/2 1.x BMP of a board (12-byte header: 16-bit width and height)",
         "upload: stored as 640 x 480 (one header parser for upload and decode; the worker read 1966120 x 1572865 "
         "px and refused it); detection found", "used (read by the same parser)"),
    Case("jpeg_scan_bomb", "a 0.67 MB progressive 4000 x 4000 JPEG of 20,000 end-of-band scans",
         "upload: rejected 'progressive JPEG with more than 100 scans (...): re-save it as a baseline JPEG', counted "
         "from its markers (was stored; each decode took 34.6 s and queued every preview behind it)",
         "the same per-image reason, before OpenCV decodes it"),
    Case("tiff_tile_bomb", "a 250 KB TIFF declaring 1024 x 1024 px in one deflated 16000 x 16000 tile",
         "upload: rejected 'TIFF tile of 16000 x 16000 px in a 1024 x 1024 px image: decoding it would allocate "
         "977 MB ...' (was stored; each decode peaked at 1.1 GB)", "the same per-image reason, before OpenCV decodes it"),
    Case("pgm_comment_bomb", "a PGM whose header holds a 45 MB comment",
         "upload: rejected 'damaged PGM/PPM file (its header gives no width, height and maximum value within its "
         "first 64 KB)' at once (the byte-by-byte reader spent 127 s of the web process)", "the same per-image reason"),
    Case("decode_time_scan_bomb", "the JPEG scan bomb already in the data dir (stored before these checks)",
         "detection not_found with the same reason: the worker's decode reads the header first", "not applicable"),
    Case("decode_time_tile_bomb", "the TIFF tile bomb already in the data dir",
         "detection not_found with the same reason", "not applicable"),
    Case("worker_memory_cap", "a decode that needs more memory than a worker may have",
         "pool workers run under RLIMIT_AS (their size at start + CAMSENSOR_WORKER_MEMORY_MB); the decode's reason "
         "'decoding it needs more memory than this process may use (...)', the worker lives on",
         "the same in the CLI's pool workers"),
    Case("cross_site_origin", "with no token, an upload, rerun, cancel, exclude or delete sent with Origin: "
                              "http://evil.example (also Origin: null, another local port, Sec-Fetch-Site: "
                              "cross-site or same-site)",
         "403 'refused: a page of http://evil.example may not change data here (...)'; nothing changes (the upload "
         "was stored and the rerun and cancel ran); reads, the dashboard itself, scripts without browser headers "
         "and CAMSENSOR_CORS_ORIGINS pass", "not applicable"),
    Case("dns_rebinding", "any request with Host: evil.example (a name re-resolved to 127.0.0.1)",
         "400 'this server does not answer to the host name 'evil.example' (...): open it as http://127.0.0.1:PORT/ "
         "or add the name to CAMSENSOR_ALLOWED_HOSTS' (every Host was served); IP addresses, localhost, *.localhost "
         "and the configured names pass", "not applicable"),
    Case("split_label_rules", "split with label_prefix holding a newline, U+202E or NUL; or a misspelt "
                              "{\"edges\": [100]}",
         "422 naming the character, as POST and PATCH do (was: sessions made with them); 'edges: is not a known "
         "field' (was ignored: an automatic split); every request body refuses unknown keys", "not applicable"),
    Case("names_lookalike", "session labels 'near' and 'near' + U+200B / U+00AD / U+E000, or 'ｎｅａｒ' (NFKC)",
         "invisible characters: 422 naming them; 'ｎｅａｒ' beside 'near': 409 'project N already has a session "
         "labelled 'near' ('ｎｅａｒ' looks the same: labels are compared as shown) ...' (both were accepted and every "
         "export wrote both as 'near')", "the same: exit 2 with the reason"),
    Case("cli_outputs", "--out or --report naming a folder, under a file, a name too long to create, the same "
                        "file twice, or the --corners file / an input image",
         "not applicable", "one 'camsensor: error:' line and exit 2 before detection starts; the input unchanged; no "
                           ".tmp (was IsADirectoryError after the whole run, a 5.4 MB .tmp left, the corners file "
                           "overwritten)"),
    Case("cli_corners_deep", "a corners JSON nested 100,000 deep", "not applicable",
         "exit 2 'FILE nests its JSON arrays or objects too deeply to read (...)' (was a RecursionError, exit 1)"),
    # --- third round: the job service (the Dask scheduler, waits, derived files) ------------------
    # Tests: SERVICE_CASE_TESTS in test_service_cases.py names the test of each.
    Case("dask_pickled_result", "a Dask worker patched through the scheduler (client.run) returns an object that "
         "runs code when it is unpickled",
         "refused unread (the server reads results as msgpack, never pickle): the analysis fails 'a Dask worker sent "
         "a result that is not plain data, refused unread (...)'; no code runs in the server (it ran in `camsensor "
         "serve`)", "`analyze --dask`: the same refusal in one error line, exit 2"),
    Case("dask_hostile_progress", "progress events with progress NaN or inf, a 5 MB stage, another job's key",
         "ignored or clamped: the row's progress stays finite in [0, 1], its stage is at most 120 characters; the "
         "simulation succeeds (NaN failed it: 'NOT NULL constraint failed: simulations.progress'; every poll was 5 MB)",
         "not applicable"),
    Case("dask_plain_tcp", "CAMSENSOR_DASK_SCHEDULER=tcp://10.0.0.5:8786: plain TCP to a scheduler off this machine",
         "`serve` refuses to start, one line, exit 2: '... is plain TCP off this machine: whoever can reach that "
         "scheduler can run code on its workers and in this server. Use tls:// with CAMSENSOR_DASK_TLS_CA_FILE/_CERT/"
         "_KEY (...), or, if only machines you control can reach it, state so with CAMSENSOR_DASK_PRIVATE_NETWORK=on'",
         "`analyze --dask tcp://10.0.0.5:8786`: the same message, exit 2"),
    Case("dask_tls_no_certificate", "a client at a TLS scheduler without a certificate of the cluster's CA, or over "
         "plain TCP", "refused (mutual TLS: scripts/dask_tls.sh, CAMSENSOR_DASK_TLS_*); the server with its "
         "certificate runs analyses there, equal to the local executor's", "not applicable"),
    Case("health_scheduler_address", "GET /api/health without the token, on a server with CAMSENSOR_API_TOKEN",
         "names no scheduler: executor.scheduler is null and the address is cut from the message; GET "
         "/api/executor (behind the token) has it (health showed it to anyone)", "not applicable"),
    Case("dask_scheduler_hung", "the scheduler SIGSTOPped under a running server, 45 health probes at once",
         "every probe answers 200 (the cluster's status is kept in the background); an uncached preview is a 503 "
         "with Retry-After; a new analysis fails within CAMSENSOR_DASK_WAIT_S: 'the Dask scheduler did not answer "
         "... (CAMSENSOR_DASK_WAIT_S)', never 'has no workers' (health blocked 280 s, previews past 60 s, then the "
         "whole server)", "not applicable"),
    Case("dask_no_scheduler_preview", "a preview while no scheduler listens",
         "503 'no worker can render previews now: cannot reach the Dask scheduler at ...' with Retry-After (was a "
         "500 after 10 s)", "not applicable"),
    Case("dask_previews_without_data_dir", "previews on Dask workers that do not see the data dir (auto, send)",
         "200: the image's bytes travel with the task (was a 422 with the server's file path)", "not applicable"),
    Case("decode_never_ends", "a stored image whose read never ends (a FIFO in place of its file: what a decode "
         "bomb is to the watchdog, with no machine-dependent time)",
         "its detection not_found 'its detection was stopped after N s: decoding or searching this image takes too "
         "long; re-encode it (...); the limit is CAMSENSOR_DETECT_TIME_LIMIT_S'; its worker replaced, the images "
         "its task had finished kept, the analysis goes on",
         "not covered: the CLI's own pool has no watchdog (it reads the user's own files)"),
    Case("dask_render_never_ends", "the same FIFO previewed on Dask workers that read the data dir",
         "the worker ends itself at CAMSENSOR_PREVIEW_TIME_LIMIT_S and its nanny starts a fresh one; 422 'image N "
         "cannot be shown: every worker that rendered it died doing it (...)'", "not applicable"),
    Case("dask_image_kills_worker", "an image whose detection ends its Dask worker (as running out of memory does)",
         "its chunk is tried again one image at a time, each alone, so only that image fails: 'every Dask worker "
         "that detected this image died doing it (...)'; the analysis goes on", "not applicable"),
    Case("preview_never_renders", "a preview whose render never ends (the same FIFO)",
         "422 'image N cannot be shown: rendering it took longer than T s (CAMSENSOR_PREVIEW_TIME_LIMIT_S); ...' at "
         "the limit, its worker replaced, the answer remembered (no worker taken again); /api/health and "
         "/api/projects answer meanwhile (previews queued behind detections, and a waiting one held a thread)",
         "not applicable"),
    Case("previews_flood", "more uncached previews at once than the preview pool queues (CAMSENSOR_PREVIEW_QUEUE)",
         "503 'too many previews are being rendered (...); retry shortly' with Retry-After: 2", "not applicable"),
    Case("previews_concurrent", "30 requests at once for one uncached preview",
         "one render and 30 identical answers; nothing kept in memory after (a lock per preview stayed forever)",
         "not applicable"),
    Case("preview_orphans", "deleting an image, a session or a project that has previews",
         "their previews go too (46 JPEGs stayed, some at full resolution)", "not applicable"),
    Case("preview_leftovers", "preview files no row refers to, temp files, after a crash",
         "swept at the next start (*.tmp files survived restarts)", "not applicable"),
    Case("preview_quota", "previews of a project at its quota",
         "previews count in CAMSENSOR_PROJECT_QUOTA_MB (the upload answers' used_bytes include them); one that "
         "would pass the quota is shown, not kept (previews were outside the quota)", "not applicable"),
    Case("preview_disk_full", "a preview while the disk is full",
         "507 'the server cannot store the preview (No space left on device); free disk space and retry', no temp "
         "file left (was a 500, leaving *.tmp files)", "not applicable"),
    Case("if_none_match_forms", "If-None-Match with W/\"...\", a list of tags, or *",
         "304 (was a 200: only the exact tag matched)", "not applicable"),
    Case("compare_same_names", "comparing analyses of different photos that have the same names, and of the same "
         "photos renamed", "photos paired by content (sha256): nothing shared, all shared (paired by file name, "
         "the intervals were off by up to 19%)", "not applicable"),
]


# --------------------------------------------------------------------------- rendered images

@cache
def good_views(n: int = 6, seed: int = 11, band=(0.6, 0.9)) -> tuple[bytes, ...]:
    """`n` PNGs (640 x 480) of the 9x6 board at varied poses: the detector finds each."""
    return tuple(encode_png(g) for g in good_grays(n, seed, band))


@cache
def good_grays(n: int = 6, seed: int = 11, band=(0.6, 0.9)) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    camera = default_camera("paper")
    poses = random_poses(BOARD, camera, band, n, rng)
    return tuple(render_board_image(camera, BOARD, T, rng, blur_px=0.5, image_noise_gray=1.5) for T in poses)


@cache
def one_pose_views(n: int = 4, seed: int = 3) -> tuple[bytes, ...]:
    """`n` different files of the board at one and the same pose (only the pixel noise differs)."""
    rng = np.random.default_rng(seed)
    camera = default_camera("paper")
    (T,) = random_poses(BOARD, camera, (0.6, 0.9), 1, rng)
    return tuple(encode_png(render_board_image(camera, BOARD, T, rng, blur_px=0.5, image_noise_gray=1.5))
                 for _ in range(n))


def blank_png(seed: int = 0, size=(640, 480)) -> bytes:
    gray = np.full((size[1], size[0]), 128, np.uint8)
    gray[seed % size[1], seed % size[0]] = 0        # distinct content per seed
    return encode_png(gray)


def blurred_png() -> bytes:
    return encode_png(cv2.GaussianBlur(good_grays()[0], (0, 0), 12))


def resized_png(width: int = 800, height: int = 600) -> bytes:
    return encode_png(cv2.resize(good_grays()[1], (width, height), interpolation=cv2.INTER_AREA))


def png16() -> bytes:
    gray16 = good_grays()[2].astype(np.uint16) * 257
    return cv2.imencode(".png", gray16)[1].tobytes()


def rgba_png() -> bytes:
    """The board in colour with a transparent background (alpha 0 where the image is background gray)."""
    gray = good_grays()[3]
    bgra = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGRA)
    bgra[:, :, 0] = np.clip(gray.astype(int) * 0.8, 0, 255).astype(np.uint8)   # a tint: really colour
    return cv2.imencode(".png", bgra)[1].tobytes()


def jpeg(gray: np.ndarray, quality: int = 95) -> bytes:
    return cv2.imencode(".jpg", gray, [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes()


def exif_rotated_jpeg(orientation: int = 6) -> bytes:
    """A JPEG of a board with an APP1 Exif segment whose Orientation tag asks viewers to rotate it."""
    data = jpeg(good_grays()[4])
    ifd = struct.pack("<H", 1) + struct.pack("<HHIHH", 0x0112, 3, 1, orientation, 0) + struct.pack("<I", 0)
    tiff = b"II*\x00" + struct.pack("<I", 8) + ifd
    payload = b"Exif\x00\x00" + tiff
    app1 = b"\xff\xe1" + struct.pack(">H", len(payload) + 2) + payload
    return data[:2] + app1 + data[2:]


def truncated_jpeg() -> bytes:
    data = jpeg(good_grays()[5])
    return data[:int(len(data) * 0.6)]


png_chunk = handmade_images.png_chunk
png_bomb = lru_cache(maxsize=None)(handmade_images.png_bomb)   # 30000 x 30000 px from ~850 KB


def png_zero_padded(mb: float = 5) -> bytes:
    """A PNG signature, then zeros: what a 0.96 MB zip of 20 such 49 MB members stored (981 MB)."""
    return b"\x89PNG\r\n\x1a\n" + b"\x00" * int(mb * 1024 * 1024)


def png_trailing_zeros(mb: float = 6) -> bytes:
    return good_views()[0] + b"\x00" * int(mb * 1024 * 1024)


def truncated_png(n_bytes: int = 300) -> bytes:
    return good_views()[0][:n_bytes]


deep_rgba_png = lru_cache(maxsize=None)(handmade_images.deep_rgba_png)   # 49 MP, 392 MB decoded, ~400 KB


jpeg_scan_bomb = lru_cache(maxsize=None)(handmade_images.progressive_jpeg_bomb)   # 4000 x 4000, 20,000 scans
tiff_tile_bomb = lru_cache(maxsize=None)(handmade_images.tiff_tile_bomb)         # 1024 x 1024, one 16000 px tile
pgm_comment_bomb = lru_cache(maxsize=None)(handmade_images.pgm_comment_bomb)     # a 45 MB comment


HTML_AS_PNG = b"<!doctype html><html><body><script>alert(document.cookie)</script></body></html>"
TEXT_AS_PNG = b"this is a text file, not a picture\n"
TRUNCATED_PNG_HEADER = b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIH"


# --------------------------------------------------------------------------- zips

def make_zip(members: dict[str, bytes], dirs=(), compression=zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression) as z:
        for d in dirs:
            z.writestr(zipfile.ZipInfo(d), b"")
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def zip_bad_utf8_name() -> bytes:
    """A member flagged as UTF-8 (bit 11) whose name bytes are not UTF-8."""
    data = bytearray(make_zip({"caf\u00e9.png": good_views()[0]}))
    assert data.count("caf\u00e9".encode()) == 2            # local and central header
    return bytes(data).replace("caf\u00e9".encode(), b"caf\xff\xfe")


def zip_bomb_member(mb: int = 60) -> bytes:
    """One member of `mb` MB of zeros after a PNG header: ~60 KB on the wire."""
    return make_zip({"bomb.png": b"\x89PNG\r\n\x1a\n" + b"\x00" * (mb * 1024 * 1024)})


def zip_bomb_lying(real_mb: int = 30, declared_bytes: int = 1024) -> bytes:
    """A member whose local and central headers declare `declared_bytes` while its deflate
    data inflates to `real_mb` MB (the classic trick against unpackers that trust the data)."""
    raw = b"\x89PNG\r\n\x1a\n" + b"\x00" * (real_mb * 1024 * 1024)
    data = bytearray(make_zip({"liar.png": raw}))
    real = struct.pack("<I", len(raw))
    fake = struct.pack("<I", declared_bytes)
    # local header: uncompressed size at offset 22; central header: at offset 24 after its signature
    assert data[22:26] == real
    data[22:26] = fake
    central = data.rfind(b"PK\x01\x02")
    assert data[central + 24:central + 28] == real
    data[central + 24:central + 28] = fake
    return bytes(data)


# --------------------------------------------------------------------------- multipart by hand

def multipart_body(files: list[tuple[bytes, bytes]], boundary: bytes = b"camsensor-hardening") -> tuple[bytes, str]:
    """(body, content type) for field `files` with raw filename bytes (so NUL and any UTF-8 go on the
    wire exactly as a hostile client would send them)."""
    parts = []
    for raw_name, data in files:
        parts.append(b"--" + boundary + b"\r\nContent-Disposition: form-data; name=\"files\"; filename=\""
                     + raw_name + b"\"\r\nContent-Type: application/octet-stream\r\n\r\n" + data + b"\r\n")
    body = b"".join(parts) + b"--" + boundary + b"--\r\n"
    return body, f"multipart/form-data; boundary={boundary.decode()}"


def variant(png: bytes, k: int) -> bytes:
    """The same PNG picture with a tEXt chunk `k` after its header: distinct bytes (no duplicate), same pixels."""
    assert png[12:16] == b"IHDR"
    end_of_ihdr = 8 + 8 + 13 + 4
    return png[:end_of_ihdr] + png_chunk(b"tEXt", b"camsensor\x00" + str(k).encode()) + png[end_of_ihdr:]
