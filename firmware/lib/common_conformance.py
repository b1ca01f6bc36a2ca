"""What every target's conformance vectors (``*_conformance.py``) share: the clock
shim and the summary lines that ``rigloop fw check`` parses.

- ``ticks_us`` / ``ticks_diff``: MicroPython's, or a CPython stand-in. Only the
  vector runners time anything; logic never reads a clock.
- ``MP``: True on MicroPython, where ``micropython.heap_lock()`` exists.
- ``held_heap(make)``: builds the application with ``make()`` and measures the heap it
  holds once built (MicroPython; None on CPython, which has no ``gc.mem_alloc``): the
  RAM a board needs besides the code and the stack.
- ``summary(...)``: prints ``HEAP``, ``LOCKED``, ``US``, optionally ``UNIT``,
  ``SAMPLES`` and ``HELD``, then ``DIGEST`` and ``IMPL``. These follow the per-step lines, and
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


def held_heap(make):
    """(app, bytes): the object ``make()`` returns and the heap bytes it holds after a
    collection (None on CPython)."""
    if not MP:
        return make(), None
    import gc
    gc.collect()
    a0 = gc.mem_alloc()
    app = make()
    gc.collect()
    return app, gc.mem_alloc() - a0


def summary(heap, ok, us, digest, digest_fmt="%04x", unit=None, samples=None, held=None):
    """The summary lines after the vectors (see the module docstring)."""
    print("HEAP %d" % heap)
    print("LOCKED %s" % ("ok" if ok else "fail"))
    print("US %d" % us)
    if unit is not None:
        print("UNIT " + unit)
    if samples is not None:
        print("SAMPLES %d" % samples)
    if held is not None:
        print("HELD %d" % held)
    print("DIGEST " + digest_fmt % digest)
    print("IMPL %s" % sys.implementation.name)
