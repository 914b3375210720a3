"""Optional MAVLink output of the controller's commands (see :mod:`uavcosim.mavlink.shim`)."""

from uavcosim.mavlink.shim import MavlinkFormat, MavlinkShim, Setpoint

__all__ = ["MavlinkFormat", "MavlinkShim", "Setpoint"]
