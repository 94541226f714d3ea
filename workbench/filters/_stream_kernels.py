"""The compiled (numba) push of the streaming DAF: one kernel call per pushed block, on ring
buffers of the filter's history (`daf_push`, its state and flags). The kernel is defined in
`workbench.filters._kernels`, beside the batch kernels it calls: numba's cache sees changes only
in the file of the cached function (numba#1833), so callers and callees share one file.
"""

from __future__ import annotations

from workbench.filters._kernels import (
    EIGHT,
    FINAL,
    POSE,
    RING,
    S_T,
    S_UNITS,
    _speed,
    daf_push,
)
from workbench.filters._kernels import compile_stream as compile_all

__all__ = ["EIGHT", "FINAL", "POSE", "RING", "S_T", "S_UNITS", "_speed", "compile_all", "daf_push"]
