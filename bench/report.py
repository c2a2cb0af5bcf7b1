"""Run the benchmarks and write docs/benchmarks.md from what they print.

    python bench/report.py                  # every benchmark (about 50 minutes)
    python bench/report.py --quick          # the quick ones (a few minutes)
    python bench/report.py trust hz         # some, by name; the other sections keep their last run
    python bench/report.py --list           # the names, commands and rough durations

Each benchmark runs as its own process, one after another (never two at once: they would time
each other), with the command shown on the page. Its stdout goes onto the page verbatim, under
the command that printed it, stamped with the date, the load average before and after, the
reference loop (bench/machine.py) just before it and its wall time. The page's header gives
the machine and the whole run's load and reference loop. A benchmark that fails keeps its
previous section and is named in the header. The page is never edited by hand: change a
benchmark or this file and run it again.
"""

from __future__ import annotations

import argparse
import ast
import datetime as dt
import os
import platform
import re
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

from machine import cpu_model, reference_loop_s

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "benchmarks.md"


@dataclass(frozen=True)
class Bench:
    title: str         # the section's heading; its anchor is the name on the command line
    script: str        # in bench/
    args: tuple[str, ...] = ()
    quick: bool = False
    minutes: float = 1.0   # rough wall time on this project's 2 cores, for --list and the run's estimate
    timeout_s: float = 3600.0

    @property
    def name(self) -> str:
        """The heading's anchor (lower case, spaces to hyphens), as links to the section write it."""
        return self.title.lower().replace(" ", "-")

    @property
    def command(self) -> str:
        return " ".join(["python", f"bench/{self.script}", *self.args])


BENCHES = (
    Bench("CLI", "bench_cli.py", ("--sizes", "39,405,1281,5000", "--rounds", "3", "--big-rounds", "1"), minutes=10),
    Bench("Solver", "bench_solver.py", ("--cv4", "off"), minutes=4),
    Bench("Start-up", "bench_startup.py", ("--runs", "5"), quick=True, minutes=0.3),
    Bench("Dashboard", "bench_page.py", ("--loads", "2", "--cold-runs", "5"), minutes=4),
    Bench("Detection", "bench_detection.py", ("--rounds", "3"), minutes=8),
    Bench("Corner accuracy", "bench_corner_accuracy.py", minutes=15),
    Bench("Parallel detection", "bench_parallel.py", minutes=1),
    Bench("Dask", "bench_dask.py", ("--images", "40", "--analyses", "4", "--rounds", "3"), minutes=8),
    Bench("Memory", "bench_memory.py", minutes=20, timeout_s=2400),
    Bench("Load", "load.py", minutes=5),
    Bench("Noise recovery", "bench_noise_recovery.py", quick=True, minutes=0.3),
    Bench("Henze-Zirkler", "bench_hz.py", quick=True, minutes=2),
    Bench("Trust", "bench_trust.py", quick=True, minutes=0.3),
    Bench("Interval coverage", "bench_coverage.py", minutes=1),
    Bench("SLAM", "bench_slam.py", quick=True, minutes=0.3),
    Bench("R per observation", "bench_observation_terms.py", quick=True, minutes=0.5),
    Bench("Front-end feature noise", "bench_detector_noise.py", minutes=4),
    Bench("Estimator defaults in SLAM", "bench_front_ends.py", ("--seeds", "20", "--steps", "8225"), minutes=15,
          timeout_s=5400),
    Bench("Rigs", "bench_rig.py", ("--seeds", "20", "--rounds", "5"), minutes=5),
    Bench("Capture shots", "bench_capture.py", ("shots", "--seeds", "20"), minutes=8),
    Bench("Capture latency", "bench_capture.py", ("latency", "--frames", "40"), minutes=1),
    Bench("Capture clients", "bench_capture.py", ("clients", "--seconds", "20"), minutes=1.5),
)
BY_NAME = {b.name: b for b in BENCHES}

SECTION = re.compile(r"<!-- bench:(?P<name>[\w-]+) -->\n(?P<body>.*?)<!-- /bench:(?P=name) -->\n", re.S)


@dataclass
class Run:
    bench: Bench
    started_utc: str
    load_before: float
    load_after: float
    loop_s: float
    wall_s: float
    returncode: int
    stdout: str
    stderr: str


def description(bench: Bench) -> str:
    """The benchmark's docstring without its usage lines: what is compared with what."""
    doc = ast.get_docstring(ast.parse((ROOT / "bench" / bench.script).read_text(encoding="utf-8"))) or ""
    kept = [line for line in doc.splitlines()
            if not re.match(r"\s*(Run: )?(PYTHONPATH=\S+ )?python bench/", line) and not line.startswith("        ")]
    return re.sub(r"\n{3,}", "\n\n", "\n".join(kept)).strip()


def run_bench(bench: Bench) -> Run:
    print(f"report: {bench.command} (about {bench.minutes:g} min) ...", file=sys.stderr, flush=True)
    loop = reference_loop_s()
    load_before = os.getloadavg()[0]
    started = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    t0 = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT / "backend"), os.environ.get("PYTHONPATH")]))}
    try:
        proc = subprocess.run([sys.executable, str(ROOT / "bench" / bench.script), *bench.args], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=bench.timeout_s)
        returncode, stdout, stderr = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as e:
        returncode = -1
        stdout = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        stderr = f"stopped after {bench.timeout_s:.0f} s"
    wall = time.perf_counter() - t0
    return Run(bench, started, load_before, os.getloadavg()[0], loop, wall, returncode, stdout, stderr)


def section(run: Run) -> str:
    b = run.bench
    printed = run.stdout.rstrip()
    outcome = "in all"
    if run.returncode:
        outcome = f"and then it failed (exit {run.returncode})"
        printed += "\n" + "\n".join(run.stderr.rstrip().splitlines()[-20:])
    fence = "~~~~" if "```" in printed else "```"
    return (f"<!-- bench:{b.name} -->\n"
            f"## {b.title}\n\n"
            f"`{b.command}`, printed {run.started_utc}: load average {run.load_before:.1f} before, "
            f"{run.load_after:.1f} after; reference loop {run.loop_s:.2f} s just before; {run.wall_s:.0f} s "
            f"{outcome}.\n\n"
            f"{description(b)}\n\n"
            f"{fence}text\n{printed.strip(chr(10))}\n{fence}\n"
            f"<!-- /bench:{b.name} -->\n")


def _version(module: str) -> str:
    try:
        from importlib.metadata import version
        return version(module)
    except Exception:   # not installed
        return "not installed"


def _first_line(cmd: list[str]) -> str:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        return (out.stdout.strip().splitlines() or ["not found"])[0] if out.returncode == 0 else "not found"
    except (OSError, subprocess.TimeoutExpired):
        return "not found"


def machine() -> str:
    mem_gib = "?"
    try:
        kb = int(re.search(r"MemTotal:\s+(\d+)", Path("/proc/meminfo").read_text()).group(1))
        mem_gib = f"{kb / 2 ** 20:.0f}"
    except (OSError, AttributeError):
        pass
    os_name = platform.platform()
    try:
        os_name = re.search(r'PRETTY_NAME="([^"]+)"', Path("/etc/os-release").read_text()).group(1)
    except (OSError, AttributeError):
        pass
    mrcal = _first_line(["dpkg-query", "-W", "-f", "${Version}", "python3-mrcal"])
    chromium = " ".join(_first_line(["/usr/bin/chromium", "--version"]).split()[:2])
    return (f"{os.cpu_count()} cores ({cpu_model()}), {mem_gib} GiB, {os_name}; Python {platform.python_version()}, "
            f"numpy {_version('numpy')}, scipy {_version('scipy')}, OpenCV {_version('opencv-python-headless')}; "
            f"{chromium}; mrcal {mrcal} (Debian's python3-mrcal)")


def header(argv: list[str], started_utc: str, loads: tuple[float, float], loops: tuple[float, float],
           ran: list[Run], failed: list[Run]) -> str:
    lines = [
        "# Benchmarks",
        "",
        "<!-- Generated by `python bench/report.py`. Do not edit by hand: change a benchmark or "
        "bench/report.py and run it again. -->",
        "",
        "This page is generated by `python bench/report.py` from what the benchmark scripts print; it is "
        "never edited by hand. Each section gives the command that printed it, when, at what load "
        "average and reference loop, then the script's own description of its sides and their output "
        "as printed. Sections not in the last run keep their earlier stamp.",
        "",
        "How to read it: every side of a comparison gets the same repeat policy, interleaved, and the "
        "medians are compared, whole process against whole process where a process is what a user "
        "waits for; synthetic corners carry 0.2 px Gaussian noise (exact corners take the solver's "
        "exact-fit exit and flatter it). The reference loop (`bench/machine.py`: 10 million Python "
        "additions, best of 3) shows how fast the cores ran at the time, which the load average does "
        "not always show (the host of a virtual machine can slow every core down). Ratios measured "
        "side by side hold when the machine slows down; absolute times do not.",
        "",
        f"Last run: `python bench/report.py{' ' + ' '.join(argv) if argv else ''}`, started {started_utc}, "
        f"on {machine()}. Load average {loads[0]:.1f} at the start, {loads[1]:.1f} at the end; reference "
        f"loop {loops[0]:.2f} s at the start, {loops[1]:.2f} s at the end. Ran: "
        + (", ".join(f"[{r.bench.name}](#{r.bench.name}) ({r.wall_s:.0f} s)" for r in ran) or "nothing") + ".",
    ]
    if failed:
        lines += ["", "Failed in the last run (their sections, if any, are from an earlier run): "
                  + "; ".join(f"`{r.bench.command}` (exit {r.returncode}: "
                              f"{(r.stderr.strip().splitlines() or ['no message'])[-1][:200]})" for r in failed) + "."]
    lines = [textwrap.fill(line, 96, break_long_words=False, break_on_hyphens=False) if len(line) > 96 else line
             for line in lines]
    lines += ["", "| section | command |", "|---|---|"]
    lines += [f"| [{b.title}](#{b.name}) | `{b.command}` |" for b in BENCHES]
    return "\n".join(lines) + "\n"


def old_sections(page_text: str) -> dict[str, str]:
    return {m["name"]: m.group(0) for m in SECTION.finditer(page_text)}


def render(head: str, sections: dict[str, str]) -> str:
    """The page: the header, then every benchmark's section in the order of BENCHES (those never
    run say so)."""
    body = []
    for b in BENCHES:
        body.append(sections.get(b.name) or (f"<!-- bench:{b.name} -->\n## {b.title}\n\n"
                                             f"`{b.command}` has not been run for this page yet.\n"
                                             f"<!-- /bench:{b.name} -->\n"))
    return head + "\n" + "\n".join(body)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"benchmarks to run (default: all): {', '.join(BY_NAME)}")
    parser.add_argument("--quick", action="store_true", help="only the quick benchmarks")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    parser.add_argument("--out", type=Path, default=PAGE)
    args = parser.parse_args(argv)
    if args.list:
        for b in BENCHES:
            print(f"{b.name:20s} {'quick ' if b.quick else '      '}~{b.minutes:g} min  {b.command}")
        print(f"all: ~{sum(b.minutes for b in BENCHES):g} min; --quick: ~{sum(b.minutes for b in BENCHES if b.quick):g} min")
        return 0
    unknown = [n for n in args.names if n not in BY_NAME]
    if unknown:
        parser.error(f"unknown benchmark {', '.join(unknown)}: choose from {', '.join(BY_NAME)}")
    chosen = [BY_NAME[n] for n in args.names] if args.names else [b for b in BENCHES if b.quick or not args.quick]
    print(f"report: {len(chosen)} benchmarks, about {sum(b.minutes for b in chosen):g} min",
          file=sys.stderr, flush=True)
    started = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    load0, loop0 = os.getloadavg()[0], reference_loop_s()
    runs = [run_bench(b) for b in chosen]
    load1, loop1 = os.getloadavg()[0], reference_loop_s()
    sections = old_sections(args.out.read_text(encoding="utf-8")) if args.out.exists() else {}
    ran, failed = [], []
    for r in runs:
        if r.returncode == 0 or r.bench.name not in sections:
            sections[r.bench.name] = section(r)
        (ran if r.returncode == 0 else failed).append(r)
        if r.returncode:
            print(f"report: {r.bench.command} failed (exit {r.returncode}):\n{r.stderr[-2000:]}", file=sys.stderr)
    args.out.write_text(render(header(argv, started, (load0, load1), (loop0, loop1), ran, failed), sections),
                        encoding="utf-8")
    print(f"report: wrote {args.out}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
