"""PX4 semantics, free of I/O: flight-mode encoding, parameters and the commander's logic."""
