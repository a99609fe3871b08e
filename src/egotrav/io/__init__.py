"""Readers and writers for the recordings egotrav consumes: frames, telemetry, calibrations, trajectories."""
