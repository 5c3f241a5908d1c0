"""User-facing errors: raised for bad input, reported as one line by the command-line entry point."""


class CCILError(Exception):
    """A mistake in the user's configuration or data; the message names the field and what was expected."""


class ConfigError(CCILError):
    """An invalid configuration value."""


class DataError(CCILError):
    """Invalid or unreadable demonstrations."""
