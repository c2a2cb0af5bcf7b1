"""bench/ stands alone: no benchmark imports a test module or puts tests/ on its path.

What the benchmarks and the tests share lives in bench/ (known_truth.py, cluster.py,
fuzz_props.py, ...) or in the package; the tests reach bench/ through pytest's `pythonpath`
(pyproject.toml). Reading tests/data (photographs) is data, not code, and allowed.

Oracle: the import statements of every bench/*.py, read with `ast`, against the module names
tests/ defines.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench"


def imported_top_names(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names


def sys_path_entries(path: Path) -> list[str]:
    """The source text of every sys.path.insert / append / slice assignment."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    found = []
    for node in ast.walk(tree):
        target = None
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("insert", "append"):
            target = node.func.value
        elif isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Subscript):
            target = node.targets[0].value
        if target is not None and ast.unparse(target) == "sys.path":
            found.append(ast.unparse(node))
    return found


def test_no_benchmark_imports_a_test_module():
    test_modules = {p.stem for p in (ROOT / "tests").rglob("*.py")} - {"conftest", "__init__"}
    bench_modules = {p.stem for p in BENCH.glob("*.py")}
    offenders = {p.name: sorted((imported_top_names(p) & test_modules) - bench_modules)
                 for p in sorted(BENCH.glob("*.py"))}
    offenders = {name: mods for name, mods in offenders.items() if mods}
    assert not offenders, f"bench/ imports test modules (move what they share into bench/ or the package): {offenders}"


def test_no_benchmark_puts_tests_on_its_path():
    offenders = {p.name: entries for p in sorted(BENCH.glob("*.py"))
                 if (entries := [e for e in sys_path_entries(p) if "tests" in e])}
    assert not offenders, f"bench/ puts tests/ on sys.path: {offenders}"


def test_the_checks_see_an_offender(tmp_path):
    script = tmp_path / "bench_x.py"
    script.write_text('import sys\nsys.path.insert(0, str(ROOT / "tests" / "core"))\nfrom test_analysis import x\n')
    assert "test_analysis" in imported_top_names(script)
    assert sys_path_entries(script) == ["sys.path.insert(0, str(ROOT / 'tests' / 'core'))"]
