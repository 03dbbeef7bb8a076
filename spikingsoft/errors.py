"""The one error type a user's mistake raises; entry points print its message alone, without a traceback."""


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message is one sentence naming it and what is accepted."""


class WriteError(OSError):
    """A file could not be written (a full disk, a quota, a read-only or vanished folder, a file that failed its
    check); the message is one sentence naming the file and what failed, and entry points print it alone."""

    def __str__(self) -> str:
        return self.args[0] if self.args else ""


USER_ERRORS = (ConfigError, WriteError)
"""What an entry point reports as its one sentence (`error: ...`) instead of a traceback."""
