"""`workbench.app.kernels.prepare`: the kernels compiled or loaded before a timed run, its cost kept
out of the scans/s and written beside it."""

from __future__ import annotations

import json

from tests.workbench.maps.synth import drive_log
from workbench.app.cli import main
from workbench.app.kernels import prepare
from workbench.rangelog import save_range_log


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
