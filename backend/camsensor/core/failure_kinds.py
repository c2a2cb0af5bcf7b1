"""One phrase per kind of failure, for every place that names one: the upload table and the images
table of the dashboard, the analysis' list of images not used, and the CLI. The detailed reason (which
board size, which border) follows the phrase; the phrase says which kind it is, always in the same
words. Pure: a reason string in, a kind and its phrase out.
"""

from __future__ import annotations

import re

__all__ = ["PHRASES", "failure_kind", "failure_phrase", "failure_text"]

PHRASES = {
    "unreadable": "not a readable image",
    "too_large": "file too large",
    "no_board": "no board found",
    "board_unusable": "board found but not usable",
    "duplicate": "same photo twice",
    "too_few_corners": "too few corners",
    "other_size": "different image size",
    "excluded": "excluded by you",
    "other": "not used",
}

# Reasons of core/detection.py, core/decode.py and store/ingest.py, by kind (first match wins).
_PATTERNS = [
    ("duplicate", re.compile(r"^same (content|photo) as ", re.I)),
    ("too_large", re.compile(r"(over the .* limit|the limit is|too many pixels|exceeds)", re.I)),
    ("board_unusable", re.compile(r"^(ChArUco )?board (found|of \d+x\d+ found|(runs off|touches|crosses|is cut by|leaves)\b)", re.I)),
    ("board_unusable", re.compile(r"^board \w+ the image border", re.I)),
    ("no_board", re.compile(r"(no chessboard|board .*not found|too small to hold a board)", re.I)),
    ("too_few_corners", re.compile(r"^only \d+ corners (found|given)", re.I)),
    ("other_size", re.compile(r"^image size \d+x\d+ differs", re.I)),
    ("unreadable", re.compile(r"(not an image|not a readable image|cannot read|cannot decode|truncated|corrupt)", re.I)),
]


def failure_kind(reason: str | None) -> str:
    """The kind of failure a reason describes (a key of PHRASES)."""
    text = reason or ""
    for kind, pattern in _PATTERNS:
        if pattern.search(text):
            return kind
    return "other"


def failure_phrase(reason: str | None) -> str:
    """The kind's phrase, e.g. "no board found"."""
    return PHRASES[failure_kind(reason)]


def failure_text(reason: str | None) -> str:
    """The phrase and the reason: "no board found: no chessboard of 9x6 inner corners found (...)";
    the phrase alone when the reason says no more."""
    phrase = failure_phrase(reason)
    if not reason:
        return phrase
    if reason.lower().startswith(phrase):   # the reason opens with the phrase already
        return reason
    return f"{phrase}: {reason}"
