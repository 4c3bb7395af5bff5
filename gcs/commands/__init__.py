"""The subcommands of ``gcs`` (gcs.cli): one module each, with ``add_parser(sub)`` and ``main``."""
