"""Pure math of the TCPF method (numpy only, batched over vehicles).

Nothing here imports asyncio, pymavlink, zenoh or touches files: every function takes arrays
and returns arrays, with a leading vehicle axis ``N``. Frames are the paper's: inertial ENU
(z up, gravity -g e3) and body FLU (b3 along thrust).
"""
