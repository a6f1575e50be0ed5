"""The state-space interface: what every explorer of one net's reachable markings answers."""

from __future__ import annotations

DEFAULT_MAX_MARKINGS = 1_000_000
