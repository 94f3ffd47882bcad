"""Makes a board model look like a DAQ: range, resolution, noise and I/O delay."""
