"""Reading the tables users bring (CSV, Parquet, NPY, WAV, python-can logs through the
DBC) behind one registry keyed by file suffix."""
