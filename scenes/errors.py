"""Exceptions shared by every stage.

``InputError`` is what a user can fix (a bad room file, an impossible camera); the CLI turns
it into a one-line message and exit status 2. Anything else is an internal error (exit 1).
"""


class InputError(ValueError):
    """A request that cannot be satisfied as given: bad file, bad value, impossible geometry."""
