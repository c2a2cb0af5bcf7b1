"""The SLAM simulation task a worker runs (the same in the local pool and on Dask).

Pure (no SQLite): it takes the simulation's inputs (store.simulations.simulation_inputs) and
returns the result as JSON bytes, which the web process checks and stores with the state
`succeeded`; a ValueError from the experiment ends the job `failed` with that reason.
"""

from __future__ import annotations

from . import outcome
from .channel import Channel


def summary(result: dict) -> str:
    """One line for the job list: the accumulated path error of each setting."""
    parts = []
    for name, setting in result.get("settings", {}).items():
        mean = ((setting.get("metrics") or {}).get("path_error_accum_m") or {}).get("mean") \
            if isinstance(setting, dict) else None
        if isinstance(mean, (int, float)):
            parts.append(f"{name} {mean:.3g} m")
    steps = (result.get("config") or {}).get("n_steps_run")
    head = f"{len(result.get('seeds', []))} seeds x {steps} steps"
    return head + ("; accumulated path error " + ", ".join(parts) if parts else "")


def simulate(channel: Channel, job: dict) -> bytes:
    """The result of a simulation from its inputs, as JSON bytes; channel.progress is also the cancel point."""
    return outcome.encode(simulation_result(job, channel.progress))


def simulation_result(job: dict, progress) -> dict:
    """The result of a simulation from its inputs; progress(stage, fraction)."""
    from ...core.slam import run_experiment

    return run_experiment(job["experiment"], job["config"], job["seeds"],
                          progress=lambda fraction, message: progress(message, fraction))
