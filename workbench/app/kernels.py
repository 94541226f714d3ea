"""The compiled kernels made ready before a timed run or the first telegram.

numba compiles a kernel on its first call and caches the machine code on disk (``cache=True``):
the first run after an install or an update spends seconds compiling (the maps' kernels ~10 s on
2 cores), every later run loads them in a fraction of a second. `prepare` does that work up
front, so a command's throughput ("scans/s") never includes it, an acquisition never compiles
while the port fills (`record`, `lms stream`, `drive`, `survey` call it before they open the
port), and the command can say what it cost. With ``WORKBENCH_MAPS_KERNELS=0`` /
``WORKBENCH_FILTERS_KERNELS=0`` / ``WORKBENCH_LMS2XX_KERNELS=0`` (the numpy reference paths)
there is nothing to prepare.
"""

from __future__ import annotations

__all__ = ["prepare"]


def prepare(*, maps: bool = True, filters: bool = True, lms2xx: bool = True) -> float | None:
    """Compile or load the kernels of the maps, of the DAF and of the LMS2xx parser and
    plausibility screen; the seconds it took, or None when all of them are switched to their
    numpy references."""
    from workbench import switches

    seconds, any_on = 0.0, False
    if filters and switches.enabled(switches.FILTERS):
        from workbench.filters import _daf_kernels

        seconds += _daf_kernels.compile_all()
        any_on = True
    if maps and switches.enabled(switches.MAPS):
        from workbench.maps import _kernels

        seconds += _kernels.compile_all()
        any_on = True
    if lms2xx and switches.enabled(switches.LMS2XX):
        from drivers.lms2xx import _kernels as lms_kernels

        seconds += lms_kernels.compile_all()
        any_on = True
    return seconds if any_on else None
