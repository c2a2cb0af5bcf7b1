"""Node-free checks of the dashboard's static files: the module graph resolves, user text
cannot become HTML (no innerHTML & co.), nothing loads from the internet, figures stay pure."""

from __future__ import annotations

import re
from pathlib import Path

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"
JS = sorted((FRONTEND / "js").rglob("*.js"))
IMPORT_RE = re.compile(r'^\s*import\s+(?:\{([^}]*)\}|\*\s+as\s+\w+|\w+)\s+from\s+"([^"]+)";', re.M)
REEXPORT_RE = re.compile(r'^\s*export\s+\{([^}]*)\}\s+from\s+"([^"]+)";', re.M)


def code(path: Path) -> str:
    """The file without comments (so prose about innerHTML or Plotly does not count)."""
    text = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)
    return re.sub(r"(^|\s)//.*$", r"\1", text, flags=re.M)


def exported_names(path: Path) -> set[str]:
    text = path.read_text()
    names = set(re.findall(r"^export\s+(?:async\s+)?(?:function|const|let|class)\s+(\w+)", text, re.M))
    for group, _src in REEXPORT_RE.findall(text):
        names |= {n.strip().split(" as ")[-1] for n in group.split(",") if n.strip()}
    return names


def test_there_is_a_dashboard():
    assert (FRONTEND / "index.html").is_file()
    assert JS, "no modules under frontend/js"


def test_every_import_resolves_to_an_exported_name():
    for path in JS:
        text = path.read_text()
        for names, src in IMPORT_RE.findall(text) + REEXPORT_RE.findall(text):
            assert src.startswith("."), f"{path.name}: bare import {src!r} (no bundler, no npm)"
            target = (path.parent / src).resolve()
            assert target.is_file(), f"{path.name}: {src} does not exist"
            missing = {n.strip().split(" as ")[0] for n in names.split(",") if n.strip()} - exported_names(target)
            assert not missing, f"{path.name} imports {missing} that {src} does not export"


def test_no_html_from_strings():
    for path in JS:
        text = code(path)
        for api in ("innerHTML", "outerHTML", "insertAdjacentHTML", "document.write", "eval(", "new Function"):
            assert api not in text, f"{path.name} uses {api}: build DOM nodes with dom.js instead"


def test_nothing_from_the_internet():
    for path in [FRONTEND / "index.html", FRONTEND / "app.css", *JS]:
        for url in re.findall(r"""(?:src|href|url\()\s*=?\s*["']?(https?://[^"')\s]+)""", path.read_text()):
            raise AssertionError(f"{path.name} loads {url}")


def test_figures_are_pure():
    for path in (FRONTEND / "js" / "figures").glob("*.js"):
        text = code(path)
        for word in ("document.", "window.", "Plotly.", "fetch("):
            assert word not in text, f"figures/{path.name} touches {word}: figures only build {{data, layout}}"


def test_only_plots_js_calls_plotly_and_only_api_js_fetches():
    for path in JS:
        text = code(path)
        if path.name != "plots.js":
            assert "Plotly." not in text.replace("window.Plotly", ""), f"{path.name} calls Plotly directly"
        if path.name != "api.js":
            assert "fetch(" not in text and "XMLHttpRequest" not in text, f"{path.name} talks to the server"


def test_index_html_preloads_every_module_of_the_app():
    """index.html fetches main.js's whole import graph at once (modulepreload): a module left out
    is found only when its importer is parsed, which waits while plotly.js holds the main thread."""
    preloaded = set(re.findall(r'<link rel="modulepreload" href="/static/(js/[^"]+)">', (FRONTEND / "index.html").read_text()))
    graph, todo = set(), [FRONTEND / "js" / "main.js"]
    while todo:
        path = todo.pop()
        rel = path.relative_to(FRONTEND).as_posix()
        if rel in graph:
            continue
        graph.add(rel)
        text = path.read_text()
        todo += [(path.parent / src).resolve() for _names, src in IMPORT_RE.findall(text) + REEXPORT_RE.findall(text)]
    assert len(graph) > 10 and not graph - preloaded, f"not preloaded: {sorted(graph - preloaded)}"
