"""The old entry point of `dispatcher.car.simcar`, for console scripts installed before it moved (a venv reinstalled from pyproject.toml no longer uses it; delete then)."""

from dispatcher.car.simcar import main

__all__ = ["main"]
