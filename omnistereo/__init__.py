"""omnistereo: command line and pipeline."""
