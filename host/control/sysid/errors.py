"""The one exception of ``rigloop sysid``: bad input, or a fit that cannot be trusted."""
from __future__ import annotations


class SysidError(ValueError):
    """Input that cannot be identified from, or a fit that cannot be trusted.

    The message names the file, column or flag at fault and says what to do.
    """
