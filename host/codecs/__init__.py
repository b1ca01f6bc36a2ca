"""Independent host-side codecs of the binary wire and file formats, declared with
`construct` and checked against the firmware's golden vectors (the firmware keeps its own
allocation-free code).

One module per format, each a construct declaration plus a small build/parse API whose
errors (subclasses of ``common.CodecError``, a ValueError) carry the firmware's reason
name: ``serial_frame`` (COBS + CRC-16 serial frame), ``sh_packet`` (40-byte short-hop
block), ``uplink`` (28-bit MWD uplink word and its payloads), ``gain_schedule`` (the WOB
gain-schedule file's canonical bytes and CRC), ``model_table`` (the classifier model
table).  Tests: ``tests/test_codecs.py``."""
