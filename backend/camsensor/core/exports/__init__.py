"""Adapters from the sensor model to the files and keys each estimator reads (one module per
consumer), and the registry of every export format (estimator_formats.py)."""

__all__: list[str] = []
