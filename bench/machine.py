"""What every benchmark prints first: the machine its figures come from."""

import platform
from pathlib import Path


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def reference_loop_s() -> float:
    """Seconds for a fixed pure-Python loop (10 million additions), best of 3: how fast this
    machine's cores run right now. About 0.4 s on this project's 2-core machine when its host
    is quiet; at a slow spell of its host it took 0.72 s, with nothing else running here and
    the load average not showing it. Every absolute time a benchmark prints moves with it;
    the ratios measured side by side, interleaved, do not."""
    import time

    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        s = 0
        for i in range(10_000_000):
            s += i
        best = min(best, time.perf_counter() - t0)
    return best
