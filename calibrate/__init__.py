"""calibrate stage (see ARCHITECTURE.md)."""
