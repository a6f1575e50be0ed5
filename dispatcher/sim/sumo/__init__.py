"""Closed-loop driving against Eclipse SUMO: world files, the bridge (every car module from SUMO state), detectors, the in-process loop, batches and the report."""
