"""What every target's conformance vectors (``*_conformance.py``) share: the clock
shim and the summary lines that ``rigloop fw check`` parses.

- ``ticks_us`` / ``ticks_diff``: MicroPython's, or a CPython stand-in. Only the
  vector runners time anything; logic never reads a clock.
- ``MP``: True on MicroPython, where ``micropython.heap_lock()`` exists.
- ``summary(...)``: prints ``HEAP``, ``LOCKED``, ``US``, optionally ``UNIT`` and
  ``SAMPLES``, then ``DIGEST`` and ``IMPL``. These follow the per-step lines, and
  ``rigloop fw check`` splits them off.
"""
import sys

try:
    import micropython  # noqa: F401
    MP = True
except ImportError:
    MP = False

try:
    from time import ticks_us, ticks_diff
except ImportError:
    import time

    def ticks_us():  # type: ignore[misc]  # CPython stand-in
        return time.perf_counter_ns() // 1000  # type: ignore[attr-defined]

    def ticks_diff(a, b):  # type: ignore[misc]
        return a - b


def summary(heap, ok, us, digest, digest_fmt="%04x", unit=None, samples=None):
    """The summary lines after the vectors (see the module docstring)."""
    print("HEAP %d" % heap)
    print("LOCKED %s" % ("ok" if ok else "fail"))
    print("US %d" % us)
    if unit is not None:
        print("UNIT " + unit)
    if samples is not None:
        print("SAMPLES %d" % samples)
    print("DIGEST " + digest_fmt % digest)
    print("IMPL %s" % sys.implementation.name)
