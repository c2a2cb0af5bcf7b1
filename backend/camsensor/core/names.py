"""The rules for user-given text that is shown back: names, labels, notes, file names.

Shown text must look like what it is. Three kinds of characters break that:
- control characters (C0, DEL, C1: NUL, ESC, BEL, CR, LF, TAB ...): they end lines in logs
  and terminals, ring bells, start escape sequences;
- bidirectional controls (U+202A-U+202E, U+2066-U+2069, U+200E/F, U+061C): an override
  turns "\u202egnp.thgie" into something that reads "eight.png";
- line and paragraph separators (U+2028, U+2029): line breaks by another name.
Text typed into a form (project names, session labels, notes) is refused with the
character named, so the user can fix it; file names come from disks and zips, where
nobody can easily rename 500 files, so the same characters are removed instead.
A name that shows nothing (only spaces and zero-width characters) is refused / unnamed.

The report and the dashboard still receive names from older data dirs: they should show
names as text in an isolated direction (<bdi>, or unicode-bidi: isolate).
"""

from __future__ import annotations

import re
import unicodedata

BIDI_CONTROLS = "\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069"
_UNSAFE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029" + BIDI_CONTROLS + "]")
_UNSAFE_KEEP_LINES = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029" + BIDI_CONTROLS + "]")   # \t \n stay
_NAMES = {"\x00": "NUL", "\x07": "BEL", "\x08": "backspace", "\t": "tab", "\n": "line feed",
          "\r": "carriage return", "\x1b": "ESC", "\x7f": "DEL", "\u2028": "line separator",
          "\u2029": "paragraph separator", "\u202e": "right-to-left override", "\u202d": "left-to-right override",
          "\u202a": "left-to-right embedding", "\u202b": "right-to-left embedding",
          "\u202c": "pop directional formatting", "\u2066": "left-to-right isolate", "\u2067": "right-to-left isolate",
          "\u2068": "first strong isolate", "\u2069": "pop directional isolate", "\u200e": "left-to-right mark",
          "\u200f": "right-to-left mark", "\u061c": "Arabic letter mark"}


def char_name(ch: str) -> str:
    return f"U+{ord(ch):04X}" + (f" ({_NAMES[ch]})" if ch in _NAMES else "")


def is_blank(text: str) -> bool:
    """Nothing visible: only whitespace and format characters (zero-width space, joiners, BOM ...)."""
    return all(ch.isspace() or unicodedata.category(ch) == "Cf" for ch in text)


def check_text(text: str, *, multiline: bool = False) -> str:
    """Form text as typed, or ValueError naming the first character that cannot be shown as itself.
    `multiline` (notes) keeps tabs and line breaks; CR LF and lone CR become LF."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise ValueError(f"is not valid Unicode text: it holds a lone surrogate {char_name(text[exc.start])} at "
                         f"position {exc.start + 1} (check how the text was encoded)") from None
    if multiline:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    found = (_UNSAFE_KEEP_LINES if multiline else _UNSAFE).search(text)
    if found:
        ch = found.group()
        kind = "a bidirectional control" if ch in BIDI_CONTROLS else "a control character"
        raise ValueError(f"must not contain {kind}: {char_name(ch)} at position {found.start() + 1}"
                         + ("" if multiline else " (names are one line of plain text)"))
    return text


def clean_file_name_part(text: str) -> str:
    """One component of an uploaded file name with the unsafe characters removed (never refused:
    see the module docstring); lone surrogates, which no disk can hold in UTF-8, become "?"."""
    text = text.encode("utf-8", "replace").decode("utf-8") if _has_surrogate(text) else text
    text = _UNSAFE.sub("", text)
    return "" if is_blank(text) else text.strip()


def _has_surrogate(text: str) -> bool:
    return any("\ud800" <= ch <= "\udfff" for ch in text)
