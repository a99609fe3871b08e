"""Error types the CLI turns into one sentence on stderr and a non-zero exit: bad input (status 2), a result
that fails its check (status 1), an interruption (status 130)."""


class InputError(ValueError):
    """The user's input (a file, a flag, a recording) cannot be used; the message says why in one sentence.
    `value` names the input at fault (a config field or argument name, e.g. "height") when it is one the
    caller gives, so that the command line can add its flag."""

    def __init__(self, message: str, value: str | None = None):
        super().__init__(message)
        self.value = value


class Interrupted(Exception):
    """A long step stopped on Ctrl-C after saving what it had done; the message says how to continue."""


class Failed(Exception):
    """A run finished but its result fails a check; what it wrote is kept, and the message says what failed."""
