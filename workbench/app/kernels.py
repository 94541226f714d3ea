"""The compiled kernels made ready before a timed run or the first telegram.

numba compiles a kernel on its first call and caches the machine code on disk (``cache=True``):
the first run after an install or an update spends ~35 s compiling (the maps', the DAF's and the
LMS2xx kernels on 2 cores), every later run loads them in ~0.5 s. `prepare` does that work up
front, so a command's throughput ("scans/s") never includes it, an acquisition never compiles
while the port fills (`record`, `lms stream`, `drive`, `survey` call it before they open the
port), and the command can say what it cost. With ``WORKBENCH_MAPS_KERNELS=0`` /
``WORKBENCH_FILTERS_KERNELS=0`` / ``WORKBENCH_LMS2XX_KERNELS=0`` (the numpy reference paths)
there is nothing to prepare.

``python -m workbench.app.kernels`` is the install's build step (``make install`` runs it after
``pip install`` and again whenever a kernel's source changes): it fills numba's on-disk cache
(``__pycache__`` beside each kernel module of the tree, or ``NUMBA_CACHE_DIR``), so the first
``workbench map`` after an install loads every kernel it calls instead of compiling them
(tests/workbench/test_kernels_prepare.py holds `prepare` to every specialisation a map calls).
"""

from __future__ import annotations

import sys

__all__ = ["main", "prepare"]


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


def main() -> int:
    """Compile (or load) every kernel into numba's on-disk cache and say how long it took."""
    seconds = prepare()
    if seconds is None:
        print("kernels: switched to the numpy references, nothing to compile")
    else:
        print(f"kernels: ready in numba's cache ({seconds:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
