"""User-facing errors: every message names the offending field and value."""


class InputError(ValueError):
    """Bad scene, parameter or command-line input."""
