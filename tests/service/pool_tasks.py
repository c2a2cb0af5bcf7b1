"""Tasks for the pool tests (top level, so a spawned worker imports them by name). Each returns or
raises what its name says; `gated` waits for a file, reporting progress (its cancel point)."""

from __future__ import annotations

import os
import time
from pathlib import Path


def echo(_channel, value):
    return value


def invalid(_channel, message):
    raise ValueError(message)


def crash(_channel):
    return {}["missing"]


def die(_channel):
    os._exit(3)


def pid(_channel):
    return os.getpid()


def silent(_channel, seconds):
    """Sends nothing for `seconds` (a decode stuck in C code, as far as the watchdog can tell)."""
    time.sleep(seconds)
    return "woke"


def items_then_hang(_channel, n_before, hang_s):
    for i in range(n_before):
        _channel.item(i, f"item {i}")
    time.sleep(hang_s)
    return "never"


def gated(channel, gate: str):
    """Reports progress until the file `gate` exists; writes gate + '.started' first."""
    Path(gate + ".started").write_text(str(os.getpid()))
    k = 0
    while not Path(gate).exists():
        channel.progress("at the gate", min(0.99, k / 1000))
        k += 1
        time.sleep(0.01)
    return "through"


def order(_channel, label, log: str):
    with open(log, "a") as f:
        f.write(label + "\n")
    return label
