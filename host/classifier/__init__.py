"""The on-bit classifier: HIL campaign data sets, training and evaluation, metrics and
the fixed-point export the transmitter firmware runs."""
