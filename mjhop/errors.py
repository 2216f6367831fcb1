"""The one kind of error a user causes and can fix: a wrong value, a bad file, an impossible output path, an
unreachable service. Its message says what is wrong and how to fix it; the command line prints it as one
line and exits with status 2. Everything else is a bug and keeps its traceback."""

from __future__ import annotations


class UserInputError(ValueError):
    """Something the user gave cannot be used; the message names it and says what was expected."""
