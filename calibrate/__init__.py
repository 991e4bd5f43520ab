"""calibrate stage: corner detection, triangulation, calibration (see docs/architecture.md)."""
