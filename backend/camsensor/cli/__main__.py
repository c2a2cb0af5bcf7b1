"""`python -m camsensor.cli ...` is the `camsensor` command."""

from . import run

run()
