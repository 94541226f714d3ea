"""The switch between the compiled path of the maps (the engine) and the numpy oracle its kernels
are tested against (``WORKBENCH_MAPS_KERNELS=0`` selects the oracle); light: reading it imports
no numba."""

from __future__ import annotations

from workbench import switches

__all__ = ["ENV", "kernels_enabled"]

#: the environment variable; 0, false, no or off select the numpy oracle
ENV = switches.MAPS


def kernels_enabled() -> bool:
    """True unless ``WORKBENCH_MAPS_KERNELS`` is ``0`` (or ``false``/``no``/``off``)."""
    return switches.enabled(ENV)
