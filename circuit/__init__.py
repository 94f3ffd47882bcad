"""The analog board: its netlist, part parameters and models of it."""
