"""The one exception of ``rigloop tune``: bad input (files, options, unrepresentable gains)."""
from __future__ import annotations


class TuneError(ValueError):
    """Bad input for ``rigloop tune``; the message names the file and key and says what to do."""
