"""MAVLink as this project speaks it, on both sides of the link: the datagram codec with its
error counts (:mod:`~gcs.mavlink.codec`), the hot-path ODOMETRY decoder checked against
pymavlink (:mod:`~gcs.mavlink.hot`), MAVLink 2 signing (:mod:`~gcs.mavlink.signing`), PX4's
modes as the heartbeat encodes them (:mod:`~gcs.mavlink.px4_modes`) and the numbers both sides
agree on (:mod:`~gcs.mavlink.conventions`). ``gcs run`` flies PX4 with these alone;
``vehicle-sim`` speaks through them too, so the two cannot drift apart. Nothing here imports
the rest of ``gcs``."""
