"""``gcs sim``: the control code against the vehicle model in one process, in lockstep."""
