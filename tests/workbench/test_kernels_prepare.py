"""`workbench.app.kernels.prepare`: the kernels compiled or loaded before a timed run, its cost kept
out of the scans/s and written beside it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.workbench.maps.synth import drive_log
from workbench.app.cli import main
from workbench.app.kernels import prepare
from workbench.rangelog import save_range_log

REPO = Path(__file__).resolve().parents[2]


def test_prepare_loads_the_kernels_and_is_nothing_on_the_reference_paths(monkeypatch) -> None:
    assert prepare() >= 0.0
    monkeypatch.setenv("WORKBENCH_MAPS_KERNELS", "0")
    monkeypatch.setenv("WORKBENCH_LMS2XX_KERNELS", "0")
    assert prepare(filters=False) is None
    monkeypatch.setenv("WORKBENCH_FILTERS_KERNELS", "off")
    assert prepare() is None


def test_map_writes_the_kernel_time_beside_its_throughput(tmp_path) -> None:
    log = save_range_log(tmp_path / "drive.npz", drive_log(n_scans=40))
    assert main(["map", "-i", str(log), "-o", str(tmp_path / "run"), "--filter", "none"]) == 0
    results = json.loads((tmp_path / "run" / "manifest.json").read_text())["results"]["map"]
    assert results["kernel_seconds"] >= 0.0 and results["scans_per_s"] > 0


#: a fresh process that runs the install step (`workbench.app.kernels.main`), then maps a log the
#: ways a user does (the default chain, the plain DAF, no filter; offline and one scan per push)
#: and prints each workbench kernel's specialisations the maps added after the step: on a fresh
#: install each of those is compiled in the user's first map (~10 s of numba a kernel)
_MAP_AFTER_THE_STEP = """
import json, sys
from numba.core.registry import CPUDispatcher

def specialisations():
    return {
        f"{module}.{name}": set(map(str, obj.signatures))
        for module, mod in list(sys.modules.items()) if module.startswith("workbench")
        for name, obj in vars(mod).items() if isinstance(obj, CPUDispatcher)
    }

from workbench.app import kernels
kernels.main()
warmed = specialisations()
from workbench.app.cli import main
from workbench.filters.chainfiles import default_motion_chain
from workbench.maps import MapPipeline
from workbench.rangelog import load_range_log

log, out = sys.argv[1], sys.argv[2]
for i, extra in enumerate(([], ["--filter", "daf"], ["--filter", "none"])):
    assert main(["map", "-i", log, "-o", f"{out}/{i}", *extra]) == 0
pipe = MapPipeline(None, None, default_motion_chain())
for scan in load_range_log(log):
    pipe.push(scan)
pipe.finish()
added = {k: sorted(v - warmed.get(k, set())) for k, v in specialisations().items()}
print(json.dumps({k: v for k, v in added.items() if v}))
"""


@pytest.mark.slow
def test_after_the_install_step_a_map_needs_no_other_kernel(tmp_path) -> None:
    """`python -m workbench.app.kernels` (what `make install` runs) compiles every specialisation
    of the kernels a map calls, so numba's cache holds them all and the first map after an
    install loads rather than compiles: mapping in the same process adds none."""
    log = save_range_log(tmp_path / "drive.npz", drive_log(n_scans=60, noise=0.01))
    child = subprocess.run(
        [sys.executable, "-c", _MAP_AFTER_THE_STEP, str(log), str(tmp_path / "runs")],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        check=True,
    )
    assert "ready in numba's cache" in child.stdout
    assert json.loads(child.stdout.strip().splitlines()[-1]) == {}


def test_after_prepare_a_recording_with_a_map_compiles_nothing(tmp_path) -> None:
    """`record --map` through the virtual LMS291 after `prepare`: no compiled kernel gains a
    specialisation (numba compiles one per argument type: a read-only buffer is another type),
    so no scan waits for a compile while the port fills."""
    import importlib

    from numba.core.registry import CPUDispatcher

    from drivers.lms2xx.virtual import VirtualLMS291

    modules = [
        "workbench.maps._kernels.deskew",
        "workbench.maps._kernels.ticks",
        "workbench.maps._kernels.dense",
        "workbench.maps._kernels.live",
        "workbench.filters._daf_kernels",
        "drivers.lms2xx._kernels",
    ]

    def signatures() -> dict[str, set[str]]:
        out = {}
        for name in modules:
            mod = importlib.import_module(name)
            for attr in dir(mod):
                fn = getattr(mod, attr)
                if isinstance(fn, CPUDispatcher):
                    out[f"{name}.{attr}"] = {str(s) for s in fn.signatures}
        return out

    prepare()
    before = signatures()
    with VirtualLMS291(paced=False) as dev:
        port = dev.serve_pty()
        argv = ["--quiet", "record", "--port", port, "--baud", "500000", "--count", "60"]
        assert main([*argv, "--out", str(tmp_path / "run.mcap"), "--map"]) == 0
    after = signatures()
    assert {
        k: after[k] - before.get(k, set()) for k in after if after[k] - before.get(k, set())
    } == {}
