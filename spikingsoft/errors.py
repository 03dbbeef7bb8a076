"""The one error type a user's mistake raises; entry points print its message alone, without a traceback."""


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message is one sentence naming it and what is accepted."""
