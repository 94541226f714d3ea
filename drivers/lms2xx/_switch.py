"""The switch between the compiled LMS2xx kernels (`_kernels`, numba) and their numpy
references (``WORKBENCH_LMS2XX_KERNELS=0`` selects the references), and the kernels loaded once
per process when the first reply parser is made. Light: reading the switch imports no numba.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

from drivers.lms2xx.telegram import MAX_LEN, STX, Reply, reply
from workbench import switches

__all__: list[str] = []  # helpers of `measurement` and `parser`


def _kernels_on() -> bool:
    """The compiled CRC unless ``WORKBENCH_LMS2XX_KERNELS=0`` (read without importing numba)."""
    return switches.enabled(switches.LMS2XX)


#: [True] once a reply parser loaded the kernels (with WORKBENCH_LMS2XX_KERNELS=0 at that time
#: never): then `decode_measurement` uses the compiled decoder
_WARM: list[bool] = []


def _warm_kernels() -> None:
    """Import numba and load the compiled CRC (from its cache, or compile it) once per process,
    when a parser for LMS replies is made — not when the first stream arrives."""
    if _WARM or not _kernels_on():
        return
    kernels = _kernels_mod()
    kernels.frame_crcs(np.frombuffer(reply(Reply.MODE, b"\x00") * 2, np.uint8), STX, MAX_LEN)
    kernels.decode_words(np.zeros(4, np.uint8), 1, 0x1FFF, 100.0)
    _WARM.append(True)


def _kernels_mod() -> ModuleType:
    """`drivers.lms2xx._kernels` (it imports numba: only once a reply parser exists)."""
    from drivers.lms2xx import _kernels

    return _kernels
