"""Deployment: bundles written for the car, and the loader that verifies and prepares nets."""
