"""rigloop host tools: the ``rigloop`` CLI and the libraries behind it."""
__version__ = "0.1.0"
