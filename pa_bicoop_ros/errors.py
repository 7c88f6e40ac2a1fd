"""The root of the errors a user can fix (a malformed file, a bad bag, a wrong argument).

The command line prints these as one line naming the problem and exits 2; anything else is a bug
and keeps its traceback.
"""


class InputError(ValueError):
    """Bad input, described well enough to fix it."""
