"""Pan/tilt turrets: the interface every head implements and the paper's virtual stepper turret."""

from drivers.turret.base import MORCS1_TURRET, Axis, Turret, TurretConfig, TurretError, TurretLimits
from drivers.turret.virtual import VirtualTurret

__all__ = [
    "MORCS1_TURRET",
    "Axis",
    "Turret",
    "TurretConfig",
    "TurretError",
    "TurretLimits",
    "VirtualTurret",
]
