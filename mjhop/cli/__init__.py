"""The `mjhop` command line: composes library calls, owns progress bars and exit codes.

Exit codes: 0 when the command did what it was asked and every check it makes passed; 1 when a check failed
(a verdict below the requirement in `mjhop.verify.verdicts`, an unconverged optimum, a replay that stopped hopping);
2 for a user error (a bad value, a bad file, an impossible output path, an unreachable scheduler): one line
on stderr, no traceback, raised from an option or from deep inside a library call alike (`_Commands`).

The commands live by what they do (`solve`, `check`, `show`); `app` holds what they share.
"""

from importlib import import_module

from mjhop.cli.app import app, main

for _commands in ("solve", "check", "show"):  # each registers its commands on the app, in the order of `mjhop -h`
    import_module(f"mjhop.cli.{_commands}")

__all__ = ["app", "main"]
