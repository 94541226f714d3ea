"""Pan/tilt turrets: the interface every head implements and the paper's virtual stepper turret."""

from drivers.turret.base import Axis, Turret, TurretError, TurretLimits
from drivers.turret.virtual import VirtualTurret

__all__ = ["Axis", "Turret", "TurretError", "TurretLimits", "VirtualTurret"]
