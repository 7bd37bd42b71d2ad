"""The one error type the bag tools raise for bad input; the CLI prints it as one line, exit code 2."""
from __future__ import annotations


class BagError(Exception):
    """Bad input: a missing, unreadable or invalid bag, an unknown message type, a bad option value.

    The message names the file (or topic) and the problem, on one line.
    """
