"""Range groups: by the session's range tag, and by bins of measured corner range.

A tag is what the user says the board distance was (`60-90cm`, `0.6-0.9m`); the
measured range comes from the calibrated pose of each corner, so a wrong tag shows.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, cast

import numpy as np

__all__ = [
    "Group", "bin_edges_m", "format_range_label", "measured_groups", "parse_range_tag", "session_range_from_label",
    "tag_groups", "validate_range_m",
]

_TAG_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*(?:-|–|to|\.\.)\s*([0-9]*\.?[0-9]+)\s*(mm|cm|m)\s*$", re.I)
_UNIT_M = {"mm": 0.001, "cm": 0.01, "m": 1.0}
MAX_RANGE_M = 1000.0      # a checkerboard seen from further than 1 km is a typo
MIN_CORNERS_PER_BIN = 100  # below this a sigma estimate is too rough to fit a line through


@dataclass
class Group:
    label: str
    source: str                  # "tag" | "measured"
    range_m: tuple[float, float] | None   # the band (tag or bin edges); None for an untagged session
    index: np.ndarray            # (n,) indices into the corner arrays


def parse_range_tag(text: str | None) -> tuple[float, float] | None:
    """The range band a session's tag names.

    Parameters
    ----------
    text : str or None
        A tag such as "60-90cm", "0.6-0.9m" or "600-900mm"; empty or None for an untagged session.

    Returns
    -------
    (float, float) or None
        (lo, hi) in metres, or None (untagged).

    Raises
    ------
    ValueError
        With what a tag looks like, for text that is not one, or a far limit not above the near one.

    References
    ----------
    .. [1] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
       Robot Vision (CRV), 2007, section 4: images taken in bands of
       known distance, each band's residuals one group.

    Examples
    --------
    >>> from camsensor.core.groups import parse_range_tag
    >>> parse_range_tag("60-90cm"), parse_range_tag("0.6-0.9m"), parse_range_tag("")
    ((0.6, 0.9), (0.6, 0.9), None)
    """
    if text is None or not str(text).strip():
        return None
    match = _TAG_RE.match(str(text))
    if not match and str(text).strip().startswith("-"):
        raise ValueError(f"range tag {text!r} cannot be negative: write it like 60-90cm or 0.6-0.9m")
    if not match:
        raise ValueError(f"cannot read range tag {text!r}: write it like 60-90cm or 0.6-0.9m")
    scale = _UNIT_M[match.group(3).lower()]
    return validate_range_m((float(match.group(1)) * scale, float(match.group(2)) * scale), text)


def session_range_from_label(label: str) -> tuple[float, float] | None:
    """A session label that ends in a length unit is a range tag and must be valid; others are untagged."""
    if re.search(r"\d\s*(mm|cm|m)\s*$", label, re.I):
        return parse_range_tag(label)
    return None


def validate_range_m(range_m: Iterable[Any], what: object = None) -> tuple[float, float]:
    """Check a (lo, hi) band in metres: finite, 0 <= lo < hi <= MAX_RANGE_M."""
    what = what if what is not None else range_m
    try:
        lo, hi = (float(v) for v in range_m)
    except (TypeError, ValueError):
        raise ValueError(f"range {what!r} must be two numbers [lo, hi]") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"range {what!r} must be finite numbers")
    if lo < 0:
        raise ValueError(f"range {what!r} cannot be negative")
    if lo >= hi:
        raise ValueError(f"range {what!r}: the near limit must be smaller than the far limit")
    if hi > MAX_RANGE_M:
        raise ValueError(f"range {what!r} is beyond {MAX_RANGE_M:g} m; check the unit (cm or m)")
    return lo, hi


def format_range_label(range_m: tuple[float, float]) -> str:
    lo, hi = range_m
    return f"{lo * 100:.0f}-{hi * 100:.0f}cm"


class _Session(Protocol):
    """What tag_groups reads of a session (analysis.SessionInput)."""

    @property
    def label(self) -> str: ...
    @property
    def range_m(self) -> tuple[float, float] | None: ...


def tag_groups(session_of_corner: np.ndarray, sessions: Sequence[_Session]) -> list[Group]:
    """One group per session that has corners. `sessions`: SessionInput list; corner session = index."""
    groups = []
    for index, session in enumerate(sessions):
        members = np.flatnonzero(session_of_corner == index)
        if members.size:
            groups.append(Group(session.label, "tag", session.range_m, members))
    return groups


def bin_edges_m(range_m: np.ndarray, bins: str | int | Iterable[float] = "auto") -> np.ndarray:
    """Edges of measured-range bins: "auto" (equal-count bins, each >= MIN_CORNERS_PER_BIN corners,
    1 to 6 of them), an int count (equal-count), or explicit edges in metres (increasing)."""
    r = np.asarray(range_m, dtype=float)
    if r.size == 0:
        raise ValueError("no corners to bin by range")
    if isinstance(bins, str):
        if bins != "auto":
            raise ValueError(f"range bins must be 'auto', a count, or a list of edges in metres; got {bins!r}")
        count = int(np.clip(r.size // MIN_CORNERS_PER_BIN, 1, 6))
        return _equal_count_edges(r, count)
    if isinstance(bins, (int, np.integer)) and not isinstance(bins, bool):
        if not 1 <= bins <= 50:
            raise ValueError(f"range bin count must be between 1 and 50, got {bins}")
        return _equal_count_edges(r, int(bins))
    try:
        # a bool gets here (it is no count) and fails to iterate: the ValueError below
        edges = np.asarray([float(e) for e in cast("Iterable[float]", bins)])
    except (TypeError, ValueError):
        raise ValueError(f"range bin edges must be numbers in metres, got {bins!r}") from None
    if edges.size < 2 or not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0) or edges[0] < 0:
        raise ValueError("range bin edges must be at least two increasing, non-negative numbers in metres")
    return edges


def _equal_count_edges(r: np.ndarray, count: int) -> np.ndarray:
    edges = np.quantile(r, np.linspace(0, 1, count + 1))
    edges = np.round(edges, 3)           # millimetre edges read better and still separate corners
    edges[0], edges[-1] = np.floor(r.min() * 1000) / 1000, np.ceil(r.max() * 1000) / 1000
    return np.unique(edges)


def measured_groups(range_m: np.ndarray, edges_m: np.ndarray) -> list[Group]:
    """Corners binned by measured range; bins are [lo, hi) except the last, which is closed."""
    groups = []
    for i, (lo, hi) in enumerate(zip(edges_m[:-1], edges_m[1:])):
        last = i == len(edges_m) - 2
        inside = (range_m >= lo) & ((range_m <= hi) if last else (range_m < hi))
        members = np.flatnonzero(inside)
        if members.size:
            groups.append(Group(format_range_label((lo, hi)), "measured", (float(lo), float(hi)), members))
    return groups
