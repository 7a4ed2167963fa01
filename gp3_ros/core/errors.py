"""User-facing errors.

Anything the user can fix (bad config value, missing file, unknown town) raises a ``Gp3Error``
subclass with a one-line message naming the field and the value. The CLI prints it and exits 2;
nothing below the CLI prints tracebacks for such errors.
"""


class Gp3Error(Exception):
    """An error caused by user input; the message is shown as is, on one line."""

    exit_code = 2


class ConfigError(Gp3Error):
    """A configuration value is missing, of the wrong type or out of range."""


class InputError(Gp3Error):
    """A file or argument given by the user is missing or malformed."""
