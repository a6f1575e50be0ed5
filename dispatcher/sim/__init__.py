"""Scenarios: timed car messages played against the engine on virtual time."""
