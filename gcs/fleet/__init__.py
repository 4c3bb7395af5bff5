"""The fleet's control logic, free of I/O: the flight plan built from a mission (paths, phases,
gains) and the batched controller that ``gcs sim`` and ``gcs run`` both step."""
