"""Every export format of the sensor model, one registry for the CLI, the API and the dashboard.

Single-file formats (export_formats.py): json, ros, opencv, orbslam3, kalibr, mrcal.
Estimator formats, several files each (a folder from the CLI, a zip from the API):
openvins, basalt, kimera, vins (one module each in this package).

Pure: text and bytes out; the CLI and the API write them.
"""

from __future__ import annotations

import io
import zipfile
from typing import Any

from ..export_formats import DEFAULT_CAMERA_NAME, DEFAULT_FPS, FORMATS as FILE_FORMATS, export_text
from . import basalt, kimera, openvins, vins
from .constant_sigma import check_working_range

__all__ = [
    "FOLDER_FORMATS", "FORMATS", "export_download", "export_files", "export_support", "folder_probe_name",
    "zip_bytes",
]

ESTIMATOR_FORMATS = {"openvins": openvins, "basalt": basalt, "kimera": kimera, "vins": vins}
FOLDER_FORMATS = tuple(ESTIMATOR_FORMATS)
# format -> file-name suffix of the download (a zip for the estimator formats)
FORMATS: dict[str, str] = {**FILE_FORMATS, **{fmt: f"-{fmt}.zip" for fmt in ESTIMATOR_FORMATS}}
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)     # fixed: the same model gives the same bytes


def export_files(doc: dict[str, Any], fmt: str, *, camera_name: str = DEFAULT_CAMERA_NAME, fps: int = DEFAULT_FPS,
                 working_range_m: float | None = None) -> dict[str, str]:
    """{file name: text} of the model in `fmt`: one file for the single-file formats (named
    "model" + its suffix), the estimator's own file names for the folder formats.
    `working_range_m` (metres) picks where a constant noise key is evaluated (default: the
    largest sigma over the valid range); ValueError with the reason when `fmt` cannot express
    this model."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}: use one of {', '.join(FORMATS)}")
    working = check_working_range(working_range_m)
    if fmt in ESTIMATOR_FORMATS:
        if fmt == "kimera":
            return kimera.files(doc, working_range_m=working, fps=fps)
        files: dict[str, str] = ESTIMATOR_FORMATS[fmt].files(doc, working_range_m=working)
        return files
    suffix, text = export_text(doc, fmt, camera_name=camera_name, fps=fps, working_range_m=working)
    return {"model" + suffix: text}


def folder_probe_name(fmt: str) -> str:
    """A file the estimator format `fmt` always writes (the CLI checks --out's folder with it)."""
    return {"openvins": openvins.FILES[0], "basalt": basalt.FILES[0], "kimera": kimera.FILES[1],
            "vins": vins.PATCH_FILE}[fmt]


def zip_bytes(files: dict[str, str]) -> bytes:
    """A zip of {name: text} (UTF-8), deterministic: fixed dates, the given order."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, text in files.items():
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, text.encode("utf-8"))
    return buf.getvalue()


def export_download(doc: dict[str, Any], fmt: str, **options: Any) -> tuple[str, str | bytes]:
    """(file-name suffix, content) for a download: the text of a single-file format, the zip
    bytes of an estimator format (options as export_files)."""
    files = export_files(doc, fmt, **options)
    if fmt in ESTIMATOR_FORMATS:
        return FORMATS[fmt], zip_bytes(files)
    return FORMATS[fmt], next(iter(files.values()))


def export_support(doc: dict[str, Any]) -> dict[str, str | None]:
    """{format: None if `doc` can be written in it, else the reason it cannot}, for every format
    (the same reason text as export_files' ValueError: the CLI and the dashboard show it)."""
    out: dict[str, str | None] = {}
    for fmt in FORMATS:
        try:
            export_files(doc, fmt)
            out[fmt] = None
        except ValueError as exc:
            out[fmt] = str(exc)
    return out
