"""The one base class of the errors a user causes (a bad file, a bad option, a bad model).

Every such error carries a one-line message that names what was wrong; the command line
catches :class:`AtlatlError` alone, prints the line and exits with status 2, so anything else
that escapes is a bug and keeps its traceback.
"""


class AtlatlError(Exception):
    """A problem with the user's input, reported as one line."""


class UsageError(AtlatlError):
    """Options that cannot work together, or a command that cannot run as asked."""


__all__ = ["AtlatlError", "UsageError"]
