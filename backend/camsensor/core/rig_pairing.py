"""Pairing a rig's images into frames: one frame is the board at one instant, seen by each camera.

Three rules (`pair_images(rule=...)`):

- ``name``       the same file name in each camera's folder (cam0/0001.png with cam1/0001.png);
- ``digits``     the same number in the name, once the digits every image of a camera shares
                 are set aside (left01.jpg with right01.jpg; cam0_frame7.png with cam1_frame07.png);
- ``timestamp``  the nearest time stamp in the name (nanoseconds 1403636579763555584.png, or
                 seconds 1403636579.7635.png), within `max_skew_s` of the reference camera's;
- ``auto``       (the default) whichever of name and digits pairs the most frames, else timestamp.

Every image lands in a frame: an image that pairs with no other camera's is a frame of its own
camera alone (it still helps that camera's intrinsics) and is listed in `unpaired` with the reason.
Pure: names in, frames out.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import PurePosixPath
from typing import Any

__all__ = ["DEFAULT_MAX_SKEW_S", "Frame", "PAIR_RULES", "Pairing", "pair_images"]

PAIR_RULES = ("auto", "name", "digits", "timestamp")
DEFAULT_MAX_SKEW_S = 0.005   # hardware-triggered cameras agree to well under a millisecond

_DIGITS = re.compile(r"\d+")
_SECONDS = re.compile(r"(\d{9,11})\.(\d+)")   # 1403636579.763555 (seconds since 1970, with a fraction)


@dataclass
class Frame:
    key: str                       # what its images share: the name, the digits, or the time in s
    images: dict[str, str]         # camera -> image name

    @property
    def cameras(self) -> list[str]:
        return list(self.images)


@dataclass
class Pairing:
    rule: str                                   # the rule that made the frames
    cameras: list[str]                          # in rig order (the first is the reference)
    frames: list[Frame]
    unpaired: list[dict[str, Any]] = field(default_factory=list)   # {"camera", "name", "reason"}

    @property
    def n_paired(self) -> int:
        """Frames seen by two or more cameras."""
        return sum(1 for f in self.frames if len(f.images) >= 2)

    def to_dict(self) -> dict[str, Any]:
        return {"rule": self.rule, "cameras": list(self.cameras), "n_frames": len(self.frames),
                "n_paired": self.n_paired,
                "frames": [{"key": f.key, "images": dict(f.images)} for f in self.frames],
                "unpaired": [dict(u) for u in self.unpaired]}


def pair_images(names_by_camera: dict[str, list[str]], rule: str = "auto",
                max_skew_s: float = DEFAULT_MAX_SKEW_S) -> Pairing:
    """Frames of a rig from each camera's image names (the first camera is the reference).

    Parameters
    ----------
    names_by_camera : dict of camera name -> list of image names
        File names (a folder part is ignored), in any order; at least two cameras.
    rule : str
        One of PAIR_RULES.
    max_skew_s : float
        The timestamp rule's largest time difference between paired images, seconds.

    Examples
    --------
    >>> from camsensor.core.rig_pairing import pair_images
    >>> p = pair_images({"cam0": ["left01.jpg", "left02.jpg", "left03.jpg"],
    ...                  "cam1": ["right01.jpg", "right03.jpg"]})
    >>> p.rule, [f.images for f in p.frames if len(f.images) == 2]
    ('digits', [{'cam0': 'left01.jpg', 'cam1': 'right01.jpg'}, {'cam0': 'left03.jpg', 'cam1': 'right03.jpg'}])
    >>> p.unpaired
    [{'camera': 'cam0', 'name': 'left02.jpg', 'reason': 'no image of cam1 with the number 2: used for cam0 alone'}]
    """
    if rule not in PAIR_RULES:
        raise ValueError(f"unknown pairing rule {rule!r}: use one of {', '.join(PAIR_RULES)}")
    cameras = list(names_by_camera)
    if len(cameras) < 2:
        raise ValueError(f"a rig needs at least two cameras, got {len(cameras)} ({', '.join(cameras) or 'none'})")
    if not (isinstance(max_skew_s, (int, float)) and math.isfinite(max_skew_s) and max_skew_s > 0):
        raise ValueError(f"max_skew_s must be a positive number of seconds, got {max_skew_s!r}")
    for cam in cameras:
        if not names_by_camera[cam]:
            raise ValueError(f"camera {cam} has no images")
    if rule == "auto":
        tried = [_by_key(names_by_camera, r) for r in ("name", "digits")]
        best = max(tried, key=lambda p: p.n_paired)   # max keeps the first of equals: name
        if best.n_paired == 0 and _all_timestamps(names_by_camera):
            return _by_timestamp(names_by_camera, max_skew_s)
        return best
    if rule == "timestamp":
        return _by_timestamp(names_by_camera, max_skew_s)
    return _by_key(names_by_camera, rule)


def _base(name: str) -> str:
    return PurePosixPath(name.replace("\\", "/")).name


def _stem(name: str) -> str:
    return PurePosixPath(_base(name)).stem


def _natural(text: str) -> list[int | str]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def _digit_keys(names: list[str]) -> dict[str, str | None]:
    """name -> its number: the digit runs that vary over this camera's images, as integers
    ("left07.jpg" -> "7"); None for a name without varying digits."""
    runs = {n: _DIGITS.findall(_stem(n)) for n in names}
    by_count = Counter(len(r) for r in runs.values())
    out: dict[str, str | None] = {}
    for n, r in runs.items():
        same = [rr for rr in runs.values() if len(rr) == len(r)]
        varying = [i for i in range(len(r)) if len(same) < 2 or len({int(rr[i]) for rr in same}) > 1]
        if by_count[len(r)] < 2:
            varying = list(range(len(r)))   # alone of its shape: every run counts
        out[n] = "-".join(str(int(r[i])) for i in varying) if varying else None
    return out


def _by_key(names_by_camera: dict[str, list[str]], rule: str) -> Pairing:
    cameras = list(names_by_camera)
    keyed: dict[str, dict[str, list[str]]] = {}   # key -> camera -> names
    unpaired: list[dict[str, Any]] = []
    what = "the same name" if rule == "name" else "the number {key}"
    for cam in cameras:
        keys = ({n: _base(n) for n in names_by_camera[cam]} if rule == "name"
                else _digit_keys(names_by_camera[cam]))
        for name, key in keys.items():
            if key is None:
                unpaired.append({"camera": cam, "name": name,
                                 "reason": "its name has no number that changes from image to image: "
                                           f"used for {cam} alone"})
                continue
            keyed.setdefault(key, {}).setdefault(cam, []).append(name)
    frames: list[Frame] = []
    for key in sorted(keyed, key=_natural):
        per_cam = keyed[key]
        clash = {cam: names for cam, names in per_cam.items() if len(names) > 1}
        for cam, names in clash.items():
            shown = ", ".join(sorted(names)[:3])
            for name in names:
                unpaired.append({"camera": cam, "name": name,
                                 "reason": f"{len(names)} images of {cam} have {what.format(key=key)} ({shown}): "
                                           f"rename them apart; used for {cam} alone"})
                frames.append(Frame(f"{key}:{name}", {cam: name}))
        single = {cam: names[0] for cam, names in per_cam.items() if len(names) == 1}
        if not single:
            continue
        frames.append(Frame(key, single))
        if len(single) < len(cameras):
            for cam, name in single.items():
                missing = [c for c in cameras if c not in single]
                if len(single) == 1:
                    unpaired.append({"camera": cam, "name": name,
                                     "reason": f"no image of {' or '.join(missing)} with {what.format(key=key)}: "
                                               f"used for {cam} alone"})
    return Pairing(rule, cameras, frames, unpaired)


def _timestamp_s(name: str) -> float | None:
    """The time stamp in a name, seconds: a decimal number of seconds, or the longest digit run
    read as ns / us / ms / s by its length (19, 16, 13, 10 digits since 1970)."""
    stem = _stem(name)
    m = _SECONDS.search(stem)
    if m:
        return float(f"{m.group(1)}.{m.group(2)}")
    runs = _DIGITS.findall(stem)
    if not runs:
        return None
    run = max(runs, key=len)
    n = len(run)
    if n >= 18:
        scale = 1e-9
    elif n >= 15:
        scale = 1e-6
    elif n >= 12:
        scale = 1e-3
    elif n >= 9:
        scale = 1.0
    else:
        return None   # a frame counter, not a time
    return int(run) * scale


def _all_timestamps(names_by_camera: dict[str, list[str]]) -> bool:
    return all(_timestamp_s(n) is not None for names in names_by_camera.values() for n in names)


def _by_timestamp(names_by_camera: dict[str, list[str]], max_skew_s: float) -> Pairing:
    cameras = list(names_by_camera)
    ref = cameras[0]
    unpaired: list[dict[str, Any]] = []
    times: dict[str, list[tuple[float, str]]] = {}
    for cam in cameras:
        ok = []
        for name in names_by_camera[cam]:
            t = _timestamp_s(name)
            if t is None:
                unpaired.append({"camera": cam, "name": name,
                                 "reason": "no time stamp in its name (e.g. 1403636579763555584.png in ns, or "
                                           f"1403636579.7635.png in s): used for {cam} alone"})
            else:
                ok.append((t, name))
        times[cam] = sorted(ok)
    frames = {name: Frame(f"{t:.9f}", {ref: name}) for t, name in times[ref]}
    ref_times = [t for t, _ in times[ref]]
    for cam in cameras[1:]:
        taken: dict[str, tuple[float, str]] = {}   # reference image -> (|dt|, this camera's image)
        lonely: list[tuple[str, str]] = []
        for t, name in times[cam]:
            if not ref_times:
                lonely.append((name, f"{ref} has no time-stamped images"))
                continue
            j = min(range(len(ref_times)), key=lambda i: abs(ref_times[i] - t))
            dt = abs(ref_times[j] - t)
            if dt > max_skew_s:
                lonely.append((name, f"the nearest {ref} image ({times[ref][j][1]}) is {dt * 1e3:.3g} ms away, more "
                                     f"than the {max_skew_s * 1e3:g} ms allowed (max skew)"))
                continue
            ref_name = times[ref][j][1]
            if ref_name in taken:
                if taken[ref_name][0] <= dt:
                    lonely.append((name, f"{taken[ref_name][1]} is nearer in time to {ref_name}"))
                    continue
                lonely.append((taken[ref_name][1], f"{name} is nearer in time to {ref_name}"))
            taken[ref_name] = (dt, name)
        for ref_name, (_dt, name) in taken.items():
            frames[ref_name].images[cam] = name
        for name, reason in lonely:
            unpaired.append({"camera": cam, "name": name, "reason": f"{reason}: used for {cam} alone"})
            frames[f"{cam}/{name}"] = Frame(f"{cam}:{name}", {cam: name})
    for frame in frames.values():
        if len(frame.images) == 1 and ref in frame.images:
            unpaired.append({"camera": ref, "name": frame.images[ref],
                             "reason": f"no image of {' or '.join(cameras[1:])} within {max_skew_s * 1e3:g} ms: "
                                       f"used for {ref} alone"})
    return Pairing("timestamp", cameras, sorted(frames.values(), key=lambda f: _natural(f.key)), unpaired)
