"""The gamma exchange: link schedule, receive-side filter (dropouts, loss, delay), payloads and
each agent's table of what it last heard from its neighbours. Pure logic shared by ``gcs sim``
(in-process delivery) and ``gcs run`` (zenoh)."""
