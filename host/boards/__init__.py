"""Reaching a MicroPython board: flashing with mpremote, the serial link's host codec,
the virtual board and the MicroPython (WebAssembly) runners."""
