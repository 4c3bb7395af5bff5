"""What is built on the core for studying it: ``gcs bench`` and its subcommands, ``gcs sweep``
(on this machine's cores or a Dask cluster), ``gcs autopilots``, ``gcs variants``, ``gcs plot``
and ``gcs results``. Nothing below (the control law, the fleet, gcs sim, gcs run's service)
imports these."""
