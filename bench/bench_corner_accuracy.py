"""Corner accuracy: camsensor's corners against the other refinements and mrgingham, the offset
between the two colour classes of corners, and each corner's predicted covariance against the
scatter measured over noise seeds.

    python bench/bench_corner_accuracy.py [--quick] [--seeds N]

1. Real sets (tests/data): the residual sigma of cv2.calibrateCamera (an oracle independent of
   camsensor; FIX_ASPECT_RATIO, + RATIONAL_MODEL for the GoPro set, as their reference
   calibrations) fitted to each refinement's corners, on the same images from the same start
   corners. mrgingham finds square boards only: these are not.
2. Rendered boards (core/synthetic, known truth): RMS error from the true corners per axis, the
   same refinements, and mrgingham (Debian's, mrcal's detector) on square 10x10 boards.
3. Colour classes (core/colour_offset.py): the class-0 minus class-1 offset, against the truth
   on rendered boards (symmetric blur or a one-sided smear, gamma 1 or 2.2) for the bare saddle
   fit at several windows and for camsensor; on the real sets, from the calibration residuals.
4. Per-corner covariance (core/corner_uncertainty.py): per condition, the variance of each
   corner over `--seeds` noise seeds of the same rendered pose against the mean predicted one.

--quick: fewer windows, poses and seeds (what tests/core/test_detection_accuracy.py runs).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from camsensor.core import charuco, chessboard_search, corner_grid, corner_refinement, grid_checks
from camsensor.core import synthetic as syn
from camsensor.core.board import BoardSpec
from camsensor.core.colour_offset import colour_sign
from camsensor.core.detection import detect
from machine import cpu_model  # noqa: E402  (bench/ is the script folder)

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
SUBPIX_HALVES = tuple(range(1, 16))     # cv2.cornerSubPix winSize (h, h): a (2h + 1) x (2h + 1) window, 3x3 .. 31x31
SADDLE_FRACTIONS = (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
RATIONAL = cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_RATIONAL_MODEL
CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-3)


def real_sets():
    """(label, image paths, board, calibrateCamera flags): every real set in tests/data. The flags
    follow the sets' reference calibrations (tests/data/README.md)."""
    lr = DATA / "opencv_left_right"
    return [
        ("left 9x6 VGA", sorted(lr.glob("left*.jpg")), BoardSpec.chessboard(9, 6, 25), cv2.CALIB_FIX_ASPECT_RATIO),
        ("right 9x6 VGA", sorted(lr.glob("right*.jpg")), BoardSpec.chessboard(9, 6, 25), cv2.CALIB_FIX_ASPECT_RATIO),
        ("studio 10x7 1080p", sorted((DATA / "pycalib_chessboard_1080p").glob("*.jpg")),
         BoardSpec.chessboard(10, 7, 160), cv2.CALIB_FIX_ASPECT_RATIO),
        ("GoPro ChArUco 720p", sorted((DATA / "pycalib_charuco_gopro_720p").glob("*.jpg")),
         BoardSpec.parse("charuco:18x9:20:15:DICT_4X4_250"), RATIONAL),
    ]


# ---------------------------------------------------------------- the refinements compared

def start_corners(image, board):
    """The unrefined corners every refinement starts from, with their ids: the first grid
    camsensor's search locates (classic, else SB; canonical order) for chessboards, OpenCV's
    ChArUco corners for ChArUco. None when not found."""
    if board.type == "charuco":
        best = None
        for legacy in (False, True):
            c, ids, _, _ = charuco.charuco_detector(board, legacy).detectBoard(image)
            if ids is not None and (best is None or len(ids) > len(best[1])):
                best = (c.reshape(-1, 2).astype(np.float64), ids.ravel().astype(int))
        if best is None:
            return None
        order = np.argsort(best[1])
        return best[0][order], best[1][order]
    for _, grid in chessboard_search.locate_grids(image, 1.0, board, "auto"):
        return grid.reshape(-1, 2), np.arange(board.n_corners)
    return None


def refinements(images, board, halves=SUBPIX_HALVES, fractions=SADDLE_FRACTIONS, with_sb=True, starts=None):
    """{refinement label: [(corners (N, 2), ids (N,)) per image]} on the same images and starts.

    "saddle f": the bare saddle fit (no restart, no colour-offset removal) in one window per
    image of half-size f x the smallest spacing; "SB own": findChessboardCornersSB(EXHAUSTIVE |
    ACCURACY)'s corners."""
    starts = starts or [start_corners(im, board) for im in images]
    out = {"camsensor": [], "unrefined": starts}
    for im in images:
        det = detect(im, board)
        out["camsensor"].append((det.corners_px, det.ids))
    for h in halves:
        out[f"cornerSubPix {2 * h + 1}x{2 * h + 1}"] = [
            (corner_refinement.subpix_windows(im, c, np.full(len(c), h)), i) for im, (c, i) in zip(images, starts)]
    for f in fractions:
        rows = []
        for im, (c, i) in zip(images, starts):
            spacing = corner_grid.spacing_linf(corner_grid.id_grid(c, i, board)).ravel()[i]
            rows.append((corner_refinement.saddle_refine(im, c, max(2, int(f * spacing[np.isfinite(spacing)].min())))[0], i))
        out[f"saddle {f:g}"] = rows
    if with_sb and board.type == "chessboard":
        rows = []
        for im in images:
            ok, c = cv2.findChessboardCornersSB(im, (board.cols, board.rows), flags=chessboard_search.sb_flags())
            if not ok:
                rows = None
                break
            g = c.reshape(board.rows, board.cols, 2).astype(np.float64)
            rows.append((grid_checks.canonical_grid(im, g, corner_grid.grid_square_px(g)).reshape(-1, 2),
                         np.arange(board.n_corners)))
        if rows:
            out["SB own"] = rows
    return out


def calibration_residuals(views, board, size, flags):
    """cv2.calibrateCamera (an oracle independent of camsensor) on [(corners, ids)]:
    (sigma (2,) px per axis u/v, per-image largest residual norm (n,) px, residuals per view)."""
    obj = [board.object_points_m(i).astype(np.float32) for _, i in views]
    img = [np.asarray(c, np.float32).reshape(-1, 1, 2) for c, _ in views]
    _, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
    res = [i.reshape(-1, 2) - cv2.projectPoints(o, r, t, K, dist)[0].reshape(-1, 2)
           for o, i, r, t in zip(obj, img, rvecs, tvecs)]
    return np.concatenate(res).std(axis=0), np.array([np.linalg.norm(r, axis=1).max() for r in res]), res


def class_offset(errors, ids_list, cols):
    """Mean over images of (mean error of colour class 0 - that of class 1) (2,) px."""
    per_image = []
    for e, ids in zip(errors, ids_list):
        s = colour_sign(ids, cols)
        if (s > 0).sum() >= 2 and (s < 0).sum() >= 2:
            per_image.append(e[s > 0].mean(axis=0) - e[s < 0].mean(axis=0))
    return np.mean(per_image, axis=0)


def accuracy_table(sets=None, **kw):
    """[(set label, refinement label, sigma_u px, sigma_v px, worst image max residual px, worst
    image name, colour-class offset (2,) px)] on the real sets."""
    table = []
    for label, paths, board, flags in sets or real_sets():
        images = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths]
        starts = [start_corners(im, board) for im in images]
        keep = [k for k, s in enumerate(starts) if s is not None]
        images, paths, starts = [images[k] for k in keep], [paths[k] for k in keep], [starts[k] for k in keep]
        for name, views in refinements(images, board, starts=starts, **kw).items():
            sigma, worst, res = calibration_residuals(views, board, images[0].shape[::-1], flags)
            j = int(np.argmax(worst))
            table.append((label, name, float(sigma[0]), float(sigma[1]), float(worst[j]), paths[j].name,
                          class_offset(res, [i for _, i in views], board.cols)))
    return table


# ---------------------------------------------------------------- rendered boards with known truth

def rendered_set(board, n, seed, blur_px, gamma=2.2, noise_gray=2.0, psf=None, model="opencv5", range_m=(0.35, 0.8)):
    """(images, true corners (N, 2) per image) of `board` in `n` random poses."""
    cam = syn.default_camera(model)
    rng = np.random.default_rng(seed)
    poses = syn.random_poses(board, cam, range_m, n, rng)
    images = [syn.render_board_image(cam, board, T, np.random.default_rng(seed * 1000 + k), blur_px=blur_px,
                                     image_noise_gray=noise_gray, gamma=gamma, psf=psf) for k, T in enumerate(poses)]
    return images, [syn.project_corners(cam, board, T)[0] for T in poses]


def mrgingham_corners(images, gridn):
    """mrgingham's corners per image ((gridn^2, 2) or None), run as Debian ships it on PNG files;
    None for all when it is not installed."""
    exe = shutil.which("mrgingham")
    if exe is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        names = []
        for k, im in enumerate(images):
            names.append(os.path.join(tmp, f"{k:03d}.png"))
            cv2.imwrite(names[-1], im)
        out = subprocess.run([exe, "--gridn", str(gridn), *names], capture_output=True, text=True, check=True).stdout
    pts = {n: [] for n in names}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0] in pts and parts[1] != "-":
            pts[parts[0]].append((float(parts[1]), float(parts[2])))
    return [np.array(pts[n]) if len(pts[n]) == gridn * gridn else None for n in names]


def by_truth(found, truth):
    """found corners (any order) put in the truth's order by nearest neighbour; None if they do not pair up."""
    d = np.linalg.norm(found[:, None] - truth[None], axis=2)
    j = d.argmin(axis=0)
    if len(set(j.tolist())) != len(truth) or d[j, np.arange(len(truth))].max() > 3:
        return None
    return found[j]


def truth_table(quick=False):
    """[(set label, refinement label, rms_u, rms_v, images used, colour offset (2,))] on rendered boards."""
    fractions = (0.15, 0.2, 0.3) if quick else SADDLE_FRACTIONS
    halves = (2, 3, 5, 7) if quick else SUBPIX_HALVES
    n = 4 if quick else 10
    sets = [("9x6 VGA blur 0.8 gamma 2.2", BoardSpec.chessboard(9, 6, 25), 0.8),
            ("9x6 VGA blur 1.5 gamma 2.2", BoardSpec.chessboard(9, 6, 25), 1.5),
            ("10x10 VGA blur 1.0 gamma 2.2", BoardSpec.chessboard(10, 10, 20), 1.0)]
    table = []
    for label, board, blur in sets:
        images, truth = rendered_set(board, n, 11, blur)
        starts = [start_corners(im, board) for im in images]
        rows = refinements(images, board, halves=halves, fractions=fractions, with_sb=True, starts=starts)
        if board.cols == board.rows:
            mg = mrgingham_corners(images, board.cols)
            if mg is not None:
                rows["mrgingham"] = [(None if c is None else by_truth(c, t), np.arange(board.n_corners))
                                     for c, t in zip(mg, truth)]
        for name, views in rows.items():
            errors, ids_list = [], []
            for (c, ids), t in zip(views, truth):
                if c is None or c.shape != t[ids].shape:
                    continue
                # boards of cols + rows even are ordered by the image: pair up by position
                c = by_truth(c, t[ids]) if board.cols == board.rows else c
                if c is not None:
                    errors.append(c - t[ids])
                    ids_list.append(ids)
            if not errors:
                continue
            e = np.concatenate(errors)
            table.append((label, name, *np.sqrt((e ** 2).mean(axis=0)), len(errors),
                          class_offset(errors, ids_list, board.cols)))
    return table


# ---------------------------------------------------------------- colour classes

def colour_table(quick=False):
    """[(condition, refinement, offset (2,) px)]: the class offset against the truth on rendered
    boards, for the bare saddle fit at several windows and for camsensor."""
    board = BoardSpec.chessboard(9, 6, 25)
    conditions = [("blur 0.8, gamma 1", 0.8, 1.0, None), ("blur 0.8, gamma 2.2", 0.8, 2.2, None),
                  ("blur 0.8 + 2 px smear along v, gamma 1", 0.8, 1.0, syn.one_sided_smear(2.0, 1)),
                  ("blur 0.8 + 2 px smear along v, gamma 2.2", 0.8, 2.2, syn.one_sided_smear(2.0, 1)),
                  ("blur 0.8 + 3 px smear along u, gamma 0.5", 0.8, 0.5, syn.one_sided_smear(3.0, 0))]
    table = []
    for label, blur, gamma, psf in conditions:
        images, truth = rendered_set(board, 4 if quick else 10, 5, blur, gamma=gamma, noise_gray=1.5, psf=psf)
        rows = refinements(images, board, halves=(), fractions=(0.1, 0.2, 0.3, 0.4), with_sb=False)
        for name in ("saddle 0.1", "saddle 0.2", "saddle 0.3", "saddle 0.4", "camsensor"):
            errors = [c - t[i] for (c, i), t in zip(rows[name], truth)]
            table.append((label, name, class_offset(errors, [i for _, i in rows[name]], board.cols)))
    return table


# ---------------------------------------------------------------- per-corner covariance

def covariance_table(seeds=40, quick=False):
    """[(condition, pose, measured / predicted variance u, v, median per-corner ratio of the
    traces, predicted sigma_u px)]: each corner's variance over `seeds` noise seeds of one
    rendered pose against the mean of its predicted covariance (Detection.corner_cov_px2)."""
    board, cam = BoardSpec.chessboard(9, 6, 25), syn.default_camera("opencv5")
    poses = syn.random_poses(board, cam, (0.4, 0.9), 2 if quick else 4, np.random.default_rng(3))
    conditions = [("blur 0.5, noise 1", 0.5, 1.0, 1.0), ("blur 0.8, noise 2", 0.8, 2.0, 1.0),
                  ("blur 1.5, noise 3, gamma 2.2", 1.5, 3.0, 2.2)]
    table = []
    for label, blur, noise, gamma in conditions:
        for k, T in enumerate(poses):
            dets = [detect(syn.render_board_image(cam, board, T, np.random.default_rng(1000 * k + s), blur_px=blur,
                                                  image_noise_gray=noise, gamma=gamma), board) for s in range(seeds)]
            dets = [d for d in dets if d.found and d.n_corners == board.n_corners]
            corners = np.array([d.corners_px for d in dets])
            predicted = np.array([d.corner_cov_px2 for d in dets]).mean(axis=0)
            measured = corners.var(axis=0, ddof=1)
            table.append((label, k, measured[:, 0].sum() / predicted[:, 0].sum(),
                          measured[:, 1].sum() / predicted[:, 2].sum(),
                          float(np.median(measured.sum(axis=1) / (predicted[:, 0] + predicted[:, 2]))),
                          float(np.sqrt(predicted[:, 0].mean()))))
    return table


# ---------------------------------------------------------------- printing

def _pair(v):
    return f"{v[0]:+.4f} {v[1]:+.4f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer windows, poses and seeds")
    parser.add_argument("--seeds", type=int, default=40, help="noise seeds per pose for the covariance check")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    mg = shutil.which("mrgingham")
    print(f"load average {os.getloadavg()[0]:.1f}; machine: nproc={os.cpu_count()}, cpu={cpu_model()}, "
          f"OpenCV {cv2.__version__}, mrgingham {'at ' + mg if mg else 'not installed (apt-get install mrgingham)'}")
    kw = dict(halves=range(1, 8), fractions=(0.15, 0.2, 0.25, 0.3), with_sb=False) if args.quick else {}

    print("\n1. real sets: residual sigma of cv2.calibrateCamera (FIX_ASPECT_RATIO; GoPro + RATIONAL_MODEL) on the "
          "same images and start corners;\n   cornerSubPix NxN = winSize ((N-1)/2, (N-1)/2); worst = largest residual "
          "in any image; class offset = mean residual of colour class 0 - class 1")
    print(f"{'set':20s} {'refinement':18s} {'sigma_u':>8s} {'sigma_v':>8s} {'worst px':>9s} {'class offset u v':>17s}  image")
    for label, name, su, sv, worst, image, off in accuracy_table(**kw):
        print(f"{label:20s} {name:18s} {su:8.4f} {sv:8.4f} {worst:9.2f} {_pair(off):>17s}  {image}")

    print("\n2. rendered boards (opencv5 camera 640x480, noise 2 gray levels): RMS error from the true corners; "
          "mrgingham on the square board only")
    print(f"{'set':30s} {'refinement':18s} {'rms_u':>8s} {'rms_v':>8s} {'images':>6s} {'class offset u v':>17s}")
    for label, name, ru, rv, n, off in truth_table(args.quick):
        print(f"{label:30s} {name:18s} {ru:8.4f} {rv:8.4f} {n:6d} {_pair(off):>17s}")

    print("\n3. colour classes on rendered 9x6 boards (noise 1.5): class-0 minus class-1 error against the truth; "
          "'saddle f' is the bare fit in a window of f x the spacing")
    for label, name, off in colour_table(args.quick):
        print(f"{label:42s} {name:12s} {_pair(off)}")

    print(f"\n4. per-corner covariance: measured variance over {args.seeds} noise seeds / predicted (mean of "
          f"Detection.corner_cov_px2), 54 corners per pose")
    print(f"{'condition':30s} {'pose':>4s} {'ratio u':>8s} {'ratio v':>8s} {'median':>7s} {'sigma_u px':>11s}")
    for label, k, ru, rv, med, sigma in covariance_table(args.seeds, args.quick):
        print(f"{label:30s} {k:4d} {ru:8.3f} {rv:8.3f} {med:7.3f} {sigma:11.4f}")


if __name__ == "__main__":
    sys.exit(main())
