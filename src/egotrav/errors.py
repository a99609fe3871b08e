"""One error type for bad input: the CLI turns it into one sentence on stderr and a non-zero exit."""


class InputError(ValueError):
    """The user's input (a file, a flag, a recording) cannot be used; the message says why in one sentence."""


class Interrupted(Exception):
    """A long step stopped on Ctrl-C after saving what it had done; the message says how to continue."""
