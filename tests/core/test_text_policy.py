"""The one text policy (core/text_policy.py): what it removes, what it refuses, which names it
takes for the same, and the dashboard's JavaScript copy of it.

Oracles: Python's Unicode database (every control, format, separator, surrogate and private-use
code point must be removed), Unicode NFKC (look-alikes), and the JavaScript copy run by Node
on every code point, compared with the Python function's output.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import unicodedata
from pathlib import Path

import pytest

from camsensor.core import text_policy
from camsensor.core.text_policy import (BREAK_RANGES, INVISIBLE_RANGES, REMOVED_RANGES, character_class,
                                        check_text, clean_file_name_part, name_key, one_line)

COMMON_JS = Path(__file__).resolve().parents[2] / "frontend" / "js" / "figures" / "common.js"


def _removed(cp: int) -> bool:
    return any(a <= cp <= b for a, b in REMOVED_RANGES)


def test_every_invisible_or_control_code_point_is_removed():
    categories = {"Cc", "Cf", "Zl", "Zp", "Cs", "Co"}
    missing = [f"U+{cp:04X}" for cp in range(0x110000)
               if unicodedata.category(chr(cp)) in categories and not _removed(cp)]
    assert missing == []
    nothing_drawn = ["\u00ad", "\u034f", "\u115f", "\u1160", "\u3164", "\uffa0", "\ufeff", "\ufffe", "\U0010ffff"]
    assert all(_removed(ord(ch)) for ch in nothing_drawn)
    kept = ["a", " ", "\u00a0", "\u3000", "é", "\u0301", "\ufe0f", "\U0001f4f7", "\U000e0100", "ｎ"]
    assert not any(_removed(ord(ch)) for ch in kept)   # letters, spaces, marks, variation selectors stay


def _js_escape(cp: int) -> str:
    return f"\\u{cp:04x}" if cp < 0x10000 else f"\\u{{{cp:x}}}"


def test_the_javascript_classes_are_the_python_ranges():
    source = COMMON_JS.read_text(encoding="utf-8")
    for name, ranges in (("BREAKS", BREAK_RANGES), ("INVISIBLE", INVISIBLE_RANGES)):
        found = re.search(rf"^const {name} = /(.*)/gu;$", source, re.M)
        assert found, f"common.js has no {name} class"
        assert found.group(1) == character_class(ranges, _js_escape), name


@pytest.mark.skipif(shutil.which("node") is None, reason="needs Node.js to run the dashboard's JavaScript")
def test_the_javascript_one_line_matches_python_on_every_code_point(tmp_path):
    samples = [f"a{chr(cp)}b" for cp in range(0x110000)]
    samples += ["  near\u200b ", "ｎｅａｒ", "a\r\nb\u2028c\u202e\u2066d\t\te", "\u200b\u200d\ufeff", "", "x" * 300,
                "\U0001f468\u200d\U0001f469", "60-90cm\x00\x1b[2J", "gnp.thgie\u202e"]
    (tmp_path / "common.mjs").write_text(COMMON_JS.read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "in.json").write_text(json.dumps(samples), encoding="utf-8")
    script = ("import { oneLine } from './common.mjs'; import { readFileSync, writeFileSync } from 'node:fs';"
              "const s = JSON.parse(readFileSync('in.json', 'utf8'));"
              "writeFileSync('out.json', JSON.stringify(s.map(oneLine)));")
    (tmp_path / "run.mjs").write_text(script)
    subprocess.run(["node", "run.mjs"], cwd=tmp_path, check=True, timeout=120)
    js = json.loads((tmp_path / "out.json").read_text(encoding="utf-8"))
    differ = [(s, j) for s, j in zip(samples, js) if one_line(s) != j]
    assert differ == [], differ[:5]


def test_typed_names_are_refused_with_the_character_named():
    cases = {
        "near\u200b": "must not contain an invisible character: U+200B (zero-width space) at position 5",
        "\ufeffnear": "must not contain an invisible character: U+FEFF (zero-width no-break space, BOM) at position 1",
        "ne\u00adar": "must not contain an invisible character: U+00AD (soft hyphen) at position 3",
        "near\ue000": "must not contain a private-use character: U+E000 at position 5",
        "near\ufffe": "must not contain a noncharacter: U+FFFE at position 5",
        "thgie\u202e.png": "must not contain a bidirectional control: U+202E (right-to-left override) at position 6",
        "a\nb": "must not contain a control character: U+000A (line feed) at position 2",
        "\u200b\u200d": "shows nothing: it holds only spaces and invisible (zero-width) characters",
    }
    for text, message in cases.items():
        with pytest.raises(ValueError) as err:
            check_text(text)
        assert str(err.value).startswith(message), text
    assert check_text("60-90cm, Kamera 📷 ｎｅａｒ") == "60-90cm, Kamera 📷 ｎｅａｒ"   # visible text as typed
    assert check_text("line one\r\n\tline two", multiline=True) == "line one\n\tline two"


def test_look_alike_names_have_one_key():
    same = ["near", "near\u200b", " near ", "ｎｅａｒ", "n\u00adear", "near\u202e", "ne\u200dar", "near\ue000"]
    assert {name_key(s) for s in same} == {"near"}
    assert name_key("ﬁle") == name_key("file") and name_key("e\u0301") == name_key("é")   # ligature, composition
    assert len({name_key(s) for s in ("near", "Near", "near 2", "nearer")}) == 4   # what looks different stays so


def test_file_names_lose_what_does_not_show():
    assert clean_file_name_part("\u202egnp.thgie") == "gnp.thgie"
    assert clean_file_name_part("a\u200b.png") == "a.png"
    assert clean_file_name_part("\u200b\ufeff") == ""
    assert clean_file_name_part("камера_标定_📷.png") == "камера_标定_📷.png"


def test_names_in_exports_are_the_policy_form():
    """Every exporter writes one_line(label): two labels the policy keeps apart never export alike."""
    labels = ["near", "near\u200b", "near\u00ad", "near\ue000"]
    assert {one_line(s) for s in labels} == {"near"}
    assert {name_key(s) for s in labels} == {"near"}   # so only one of them can exist in a project
    assert text_policy.yaml_double_quoted('a"b\\c\u2028d') == '"a\\"b\\\\c d"'
