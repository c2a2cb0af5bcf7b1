"""The parser fuzzing of fuzz_props.py (which tests/hardening/test_fuzz_parsers.py runs bounded), for
longer and randomized:

    python bench/fuzz_long.py --minutes 10 [--only multipart_roundtrip]

Runs every property in rounds (a fresh random seed each, 2000 examples a round) until the
time is up; prints each failure's minimal example and exits 1 if any property failed.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "backend"))

from hypothesis import HealthCheck, given, settings  # noqa: E402

import fuzz_props  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument("--examples", type=int, default=2000, help="examples per property and round")
    parser.add_argument("--only", action="append", choices=sorted(fuzz_props.PROPERTIES))
    args = parser.parse_args()
    names = args.only or sorted(fuzz_props.PROPERTIES)
    deadline = time.monotonic() + args.minutes * 60
    failed, rounds = {}, 0
    while time.monotonic() < deadline and len(failed) < len(names):
        rounds += 1
        for name in names:
            if name in failed or time.monotonic() >= deadline:
                continue
            strategies, check = fuzz_props.PROPERTIES[name]
            test = settings(max_examples=args.examples, deadline=None, database=None,
                            suppress_health_check=list(HealthCheck))(given(*strategies)(check))
            started = time.monotonic()
            try:
                test()
            except Exception as exc:   # the minimal examples are in the exception's notes
                failed[name] = f"{type(exc).__name__}: {str(exc)[:300]}"
                print("".join(traceback.format_exception(exc)), file=sys.stderr)
            print(f"round {rounds} {name}: {'FAILED' if name in failed else 'ok'} "
                  f"({time.monotonic() - started:.0f} s)", flush=True)
    for name, why in failed.items():
        print(f"FAILED {name}: {why}")
    print(f"{rounds} rounds, {len(names) - len(failed)} of {len(names)} properties held")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
