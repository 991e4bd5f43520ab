"""render stage: Mitsuba 3 renders of a rig with exact labels (see docs/architecture.md)."""
