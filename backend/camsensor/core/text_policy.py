"""The one policy for user text: what a typed name may hold, what is removed wherever text is
shown or written, and when two names are the same.

Some characters are never shown as themselves (the ranges below, frozen so that the dashboard's
JavaScript copy can match them exactly, whatever Unicode version either side knows):
- breaks: controls (C0, DEL, C1: NUL, ESC, BEL, CR, LF, TAB, NEL ...) and the line and
  paragraph separators U+2028/U+2029: they end lines in logs, YAML and terminals, ring bells
  and start escape sequences;
- invisible characters: every format character (bidirectional controls, with which
  "\u202egnp.thgie" reads "eight.png"; zero-width spaces and joiners; the BOM U+FEFF; the soft
  hyphen U+00AD; invisible operators; tag characters), fillers that draw nothing (Hangul
  U+115F, U+1160, U+3164, U+FFA0; the combining grapheme joiner U+034F), private-use characters
  and noncharacters (no reader agrees on them), and lone surrogates (no UTF-8 holds them).
With them "near" and "near" + U+200B look alike, and every export would write both as "near".

Where each rule applies:
- typed text (project names, session labels, notes; the CLI's session labels): refused, with
  the character named, so the user can fix it (`check_text`); notes keep tabs and line breaks;
- file names, which come from disks and zips where nobody renames 500 files: the characters
  removed (`clean_file_name_part`);
- text written into exports, the report and the dashboard's plots: breaks become one space,
  invisible characters go (`one_line`); frontend/js/figures/common.js has the same two classes,
  held to these ranges by tests/core/test_text_policy.py;
- names that must differ (a project's session labels): compared by `name_key`, the text NFKC
  normalised (full-width, ligature and composed forms fold to one) with the removed characters
  and surplus spaces dropped, so a look-alike label is refused as a duplicate.
Older data dirs may hold names from before these rules: readers show them through `one_line`.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable, Iterable

__all__ = [
    "BREAK_RANGES", "INVISIBLE_RANGES", "REMOVED_RANGES", "char_name", "character_class", "check_label",
    "check_name", "check_text", "clean_file_name_part", "is_blank", "name_key", "one_line",
    "yaml_double_quoted",
]

BREAK_RANGES = ((0x0000, 0x001F), (0x007F, 0x009F), (0x2028, 0x2029))
BIDI_CONTROLS = "\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069"
INVISIBLE_RANGES = (
    (0x00AD, 0x00AD), (0x034F, 0x034F), (0x0600, 0x0605), (0x061C, 0x061C), (0x06DD, 0x06DD),
    (0x070F, 0x070F), (0x0890, 0x0891), (0x08E2, 0x08E2), (0x115F, 0x1160), (0x17B4, 0x17B5),
    (0x180E, 0x180E), (0x200B, 0x200F), (0x202A, 0x202E), (0x2060, 0x2064), (0x2066, 0x206F),
    (0x3164, 0x3164), (0xD800, 0xDFFF), (0xE000, 0xF8FF), (0xFDD0, 0xFDEF), (0xFEFF, 0xFEFF),
    (0xFFA0, 0xFFA0), (0xFFF0, 0xFFFB), (0xFFFE, 0xFFFF), (0x110BD, 0x110BD), (0x110CD, 0x110CD),
    (0x13430, 0x1343F), (0x1BCA0, 0x1BCA3), (0x1D173, 0x1D17A), (0xE0000, 0xE00FF), (0xE01F0, 0xE0FFF),
    (0xF0000, 0x10FFFF),
    *((plane << 16 | 0xFFFE, plane << 16 | 0xFFFF) for plane in range(1, 15)),   # noncharacters
)
REMOVED_RANGES = BREAK_RANGES + INVISIBLE_RANGES
MAX_LABEL_CHARS = 100

_NAMES = {"\x00": "NUL", "\x07": "BEL", "\x08": "backspace", "\t": "tab", "\n": "line feed",
          "\r": "carriage return", "\x1b": "ESC", "\x7f": "DEL", "\u2028": "line separator",
          "\u2029": "paragraph separator", "\u202e": "right-to-left override", "\u202d": "left-to-right override",
          "\u202a": "left-to-right embedding", "\u202b": "right-to-left embedding",
          "\u202c": "pop directional formatting", "\u2066": "left-to-right isolate", "\u2067": "right-to-left isolate",
          "\u2068": "first strong isolate", "\u2069": "pop directional isolate", "\u200e": "left-to-right mark",
          "\u200f": "right-to-left mark", "\u061c": "Arabic letter mark", "\u200b": "zero-width space",
          "\u200c": "zero-width non-joiner", "\u200d": "zero-width joiner", "\u2060": "word joiner",
          "\ufeff": "zero-width no-break space, BOM", "\u00ad": "soft hyphen", "\u3164": "Hangul filler"}


def character_class(ranges: Iterable[tuple[int, int]], escape: Callable[[int], str]) -> str:
    """A regular-expression character class of `ranges`, each code point written by `escape`."""
    return "[" + "".join(escape(a) if a == b else f"{escape(a)}-{escape(b)}" for a, b in ranges) + "]"


def _python_escape(cp: int) -> str:
    return f"\\x{cp:02x}" if cp < 0x100 else f"\\u{cp:04x}" if cp < 0x10000 else f"\\U{cp:08x}"


_BREAK = re.compile(character_class(BREAK_RANGES, _python_escape))
_INVISIBLE = re.compile(character_class(INVISIBLE_RANGES, _python_escape))
_REMOVED = re.compile(character_class(REMOVED_RANGES, _python_escape))
_REMOVED_KEEP_LINES = re.compile(character_class(
    [r for r in REMOVED_RANGES if r != (0x0000, 0x001F)] + [(0x00, 0x08), (0x0B, 0x1F)], _python_escape))


def char_name(ch: str) -> str:
    return f"U+{ord(ch):04X}" + (f" ({_NAMES[ch]})" if ch in _NAMES else "")


def _kind(ch: str) -> str:
    if _BREAK.match(ch):
        return "a control character"
    if ch in BIDI_CONTROLS:
        return "a bidirectional control"
    if unicodedata.category(ch) == "Co":
        return "a private-use character"
    if 0xFDD0 <= ord(ch) <= 0xFDEF or ord(ch) & 0xFFFE == 0xFFFE:
        return "a noncharacter"
    return "an invisible character"


def is_blank(text: str) -> bool:
    """Nothing visible: only whitespace and removed characters (zero-width space, joiners, BOM ...)."""
    return not _REMOVED.sub("", text).strip()


def check_text(text: str, *, multiline: bool = False) -> str:
    """Typed text as typed, or ValueError naming the first character that would not show as itself.
    `multiline` (notes) keeps tabs and line breaks; CR LF and lone CR become LF."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise ValueError(f"is not valid Unicode text: it holds a lone surrogate {char_name(text[exc.start])} at "
                         f"position {exc.start + 1} (check how the text was encoded)") from None
    if multiline:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    if text and is_blank(text):
        raise ValueError("shows nothing: it holds only spaces and invisible (zero-width) characters")
    found = (_REMOVED_KEEP_LINES if multiline else _REMOVED).search(text)
    if found:
        ch = found.group()
        raise ValueError(f"must not contain {_kind(ch)}: {char_name(ch)} at position {found.start() + 1}"
                         + ("" if multiline else " (names are one line of plain text)"))
    return text


def check_name(text: str, max_chars: int, *, allow_empty: bool = False, multiline: bool = False) -> str:
    """A typed name, label or note, stripped, or ValueError with the reason: empty, too long, or
    a character `check_text` refuses. The service's bodies and the CLI's labels both use it."""
    text = text.strip()
    if not text and not allow_empty:
        raise ValueError("must not be empty")
    if len(text) > max_chars:
        raise ValueError(f"{len(text)} characters is too long, the limit is {max_chars}")
    if "\x00" in text:
        raise ValueError("must not contain NUL characters")
    return check_text(text, multiline=multiline)


def check_label(text: str) -> str:
    """The one rule for a session label, wherever one is made (created, renamed, split, the CLI's)."""
    return check_name(text, MAX_LABEL_CHARS)


def clean_file_name_part(text: str) -> str:
    """One component of an uploaded file name with the removed characters removed (never refused:
    see the module docstring); "" if nothing visible is left."""
    text = _REMOVED.sub("", text)
    return "" if is_blank(text) else text.strip()


def one_line(text: object, max_chars: int | None = None) -> str:
    """`text` (str() of anything) as one printable line: breaks and runs of whitespace become one
    space, invisible characters go; no leading or trailing space. With `max_chars`, longer text
    is cut and ends in "..."."""
    s = _INVISIBLE.sub("", _BREAK.sub(" ", str(text)))
    s = re.sub(r"\s+", " ", s).strip()   # other Unicode spaces (Zs) kept as one plain space
    if max_chars is not None and len(s) > max_chars:
        s = s[: max(0, max_chars - 3)].rstrip() + "..."
    return s


def name_key(text: str) -> str:
    """What two names are compared by: equal keys look alike (see the module docstring)."""
    return one_line(unicodedata.normalize("NFKC", one_line(text)))


def yaml_double_quoted(text: object) -> str:
    """`text` as a one-line YAML double-quoted scalar that PyYAML and cv2.FileStorage both read
    back as `one_line(text)`: backslash and double quote escaped."""
    s = one_line(text)
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'
