"""Working with the firmware tree on the host: where it lives (paths), the mpy-cross
build, fw check, the board config and the code generated from the sources of truth (CAN
messages, defaults, filter coefficients, feature layout)."""
