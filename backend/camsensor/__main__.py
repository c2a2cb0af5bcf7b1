"""`python -m camsensor ...` is the `camsensor` command (`python -m cProfile -m camsensor ...` profiles it)."""

from camsensor.cli import run

run()
