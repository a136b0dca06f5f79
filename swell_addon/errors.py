"""The one exception type the core raises for bad input."""


class SwellInputError(ValueError):
    """Bad input: a file, an array or a parameter the core cannot use.

    A subclass of ``ValueError`` so callers may catch either. The message names the file, frame or
    parameter and what is wrong with it, in one line.
    """


class SwellCancelled(Exception):
    """The progress callback asked to stop; nothing was written."""
