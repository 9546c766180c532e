"""The error type for a user's mistake (a bad option, a missing file, an unknown name).

It is a ValueError, so validators and callers that expect one keep working; the CLI prints
it as one line with the fix and exit status 2, and lets every other exception (a bug in
numpy, torch or here) show its traceback. `drivelab --debug` shows it for this one too.
"""

from __future__ import annotations


class UserError(ValueError):
    """A mistake in what the user asked for; the message says how to fix it."""
