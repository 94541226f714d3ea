"""The environment switches between the compiled kernels (numba) and their numpy references,
read without importing numba: ``WORKBENCH_MAPS_KERNELS``, ``WORKBENCH_FILTERS_KERNELS``,
``WORKBENCH_LMS2XX_KERNELS``; ``0``, ``false``, ``no`` or ``off`` select the references.

>>> import os
>>> os.environ[FILTERS] = "off"; enabled(FILTERS)
False
>>> del os.environ[FILTERS]; enabled(FILTERS)
True
"""

from __future__ import annotations

import os

__all__ = ["FILTERS", "LMS2XX", "MAPS", "OFF", "enabled"]

MAPS = "WORKBENCH_MAPS_KERNELS"
FILTERS = "WORKBENCH_FILTERS_KERNELS"
LMS2XX = "WORKBENCH_LMS2XX_KERNELS"
#: the values that switch the kernels off
OFF = ("0", "false", "no", "off")


def enabled(env: str) -> bool:
    """True unless the environment variable `env` is one of `OFF` (any case, spaces ignored)."""
    return os.environ.get(env, "1").strip().lower() not in OFF
