"""The one error root of the product, and the errors perception raises.

Every error a user can cause (a bad image, a bad config file, a refused push, an absent device)
derives from `MwordError`, so the command line and the console catch one class and print one
line; anything else is a bug and keeps its traceback. It lives here, in the lowest layer, because
`robot` and `app` both build on `perception` and nothing builds under it.
"""


class MwordError(Exception):
    """A user-facing error: its message says what was wrong and what to do."""


class ConfigError(MwordError, ValueError):
    """A configuration file or value that cannot be used; the message names the key path."""


class PerceptionError(MwordError, ValueError):
    """An image or configuration perception cannot work with."""


class NoClothError(PerceptionError):
    """Segmentation found no cloth: nothing to analyse, the coverage is zero."""


# What the command line and the console catch and show as one line (OSError: a file that cannot be
# read or written); anything else is a bug and keeps its traceback.
USER_ERRORS: tuple[type[Exception], ...] = (MwordError, OSError)
