"""Where the command line writes: every output file checked before the work starts, and
written whole or not at all.

`check_outputs({"--out": path, ...}, inputs)` refuses, in one line a user can act on:
- a path that is a folder, or whose folder is missing or is a file;
- a file that cannot be created there: a temporary file is made beside it and removed, so
  permissions, read-only disks and over-long names are met now, not after an hour's analysis;
- two options naming one file, or an output that is one of the run's inputs (the corners
  file, an image): writing it would destroy what the run reads.
`write_text(path, text)` writes a temporary file beside `path` and renames it over `path`: a
failure leaves the old file (or none), and never a temporary file.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path


class OutputError(ValueError):
    """An output file the run cannot write; the message is one line for the user."""


def check_outputs(outputs: dict[str, str | None], inputs: dict[str, list[str]]) -> None:
    """`outputs`: option -> path (None: not given); `inputs`: what the run reads ("corners file",
    "image") -> paths."""
    given = {option: path for option, path in outputs.items() if path}
    read = {_real(p): what for what, paths in inputs.items() for p in paths}
    seen: dict[str, str] = {}
    for option, path in given.items():
        real = _real(path)
        if real in read:
            raise OutputError(f"{option} {path} is the {read[real]} this run reads; write to another file")
        if real in seen:
            raise OutputError(f"{seen[real]} and {option} both name {path}; give each its own file")
        seen[real] = option
        _check_writable(path)


def _real(path: str) -> str:
    return os.path.realpath(os.path.expanduser(path))


def _check_writable(path: str) -> None:
    try:
        _try_writing(path)
    except OSError as exc:   # a name too long, a folder without permission ...
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None


def _try_writing(path: str) -> None:
    target = Path(path).expanduser()
    if target.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder; give a file name in it")
    parent = Path(_real(path)).parent
    if not parent.exists():
        raise OutputError(f"cannot write {path}: folder {parent} does not exist")
    if not parent.is_dir():
        raise OutputError(f"cannot write {path}: {parent} is a file, not a folder")
    probe = _temporary_name(target)
    with open(probe, "x", encoding="utf-8"):
        pass
    os.unlink(probe)


def _temporary_name(target: Path) -> Path:
    return target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")


def write_text(path: str, text: str) -> None:
    """`text` into `path`, whole or not at all (see the module docstring)."""
    write_bytes(path, text.encode("utf-8"))


def write_bytes(path: str, data: bytes) -> None:
    """`data` into `path`, whole or not at all (see the module docstring)."""
    target = Path(path).expanduser()
    temporary = _temporary_name(target)
    try:
        with open(temporary, "xb") as f:
            f.write(data)
        os.replace(temporary, target)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        if temporary.exists():
            temporary.unlink()
