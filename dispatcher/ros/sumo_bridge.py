"""The old entry point of `dispatcher.car.sumo_bridge`, for console scripts installed before it moved (a venv reinstalled from pyproject.toml no longer uses it; delete then)."""

from dispatcher.car.sumo_bridge import main

__all__ = ["main"]
