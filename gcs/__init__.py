"""TCPF ground control: time-coordinated 3D path following for quadrotor fleets."""

__version__ = "0.1.0"
