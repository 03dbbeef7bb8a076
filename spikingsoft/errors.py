"""The one error type a user's mistake raises; entry points print its message alone, without a traceback."""


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message is one sentence naming it and what is accepted."""


class WriteError(OSError):
    """A file could not be written (a full disk, a quota, a read-only or vanished folder, a file that failed its
    check); the message is one sentence naming the file and what failed, and entry points print it alone."""

    def __str__(self) -> str:
        return self.args[0] if self.args else ""


class TrainingDiverged(RuntimeError):
    """A training whose update turned non-finite (a NaN or infinite loss, gradient, parameter or rollout value):
    it stopped without writing the non-finite state; the message is one sentence naming the iteration, what became
    non-finite, the last checkpoint left as it was and how to continue."""


USER_ERRORS = (ConfigError, WriteError, TrainingDiverged)
"""What an entry point reports as its one sentence (`error: ...`) instead of a traceback."""
