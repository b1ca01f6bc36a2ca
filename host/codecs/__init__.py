"""Independent host-side codecs of the binary wire and file formats, declared with
`construct` and checked against the firmware's golden vectors (the firmware keeps its own
allocation-free code)."""
