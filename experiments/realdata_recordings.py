"""The real recordings the real-data study reads (`experiments.realdata`), and what the study, its
pictures (`experiments.realdata_pictures`) and its acceptance run
(`experiments.realdata_acceptance`) share: where the data are, the datasets found there, a
dataset loaded with its mount, the depth edges, a cell's packed decisions."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from drivers.importers import (
    CARMEN_MOUNT,
    THREEDTK_MOUNT,
    load_3dtk_scan,
    load_carmen_log,
)
from workbench.geometry import Mount
from workbench.scan import ScanBlock

REPO = Path(__file__).resolve().parent.parent

__all__ = [
    "CEILING_CUT_M",
    "DEFAULT_DATA",
    "EDGE_JUMP_M",
    "NEAR_M",
    "datasets",
    "depth_edges",
    "load_dataset",
    "unpack_keep",
]

DEFAULT_DATA = REPO.parent / "shared" / "data" / "real"
#: a depth edge: a valid reading whose range differs from a valid beam neighbour's by more
#: than this (metres). Mixed pixels sit on such jumps; smooth surfaces seen even at 80°
#: incidence stay below it up to ~6 m (Δρ ≈ ρ·Δλ·tan θ with Δλ = 0.5°).
EDGE_JUMP_M = 0.30
#: returns this close are the robot's own body or mixed pixels on it (3DTK: ~1900 per scan)
NEAR_M = 0.25
#: the height maps keep points up to this far above the scanner (m): floor and obstacles
CEILING_CUT_M = 0.5
CARMEN_LOGS = ("intel", "aces", "csail", "fhw", "freiburg-079")
CARMEN_SCANS, CARMEN_SCANS_QUICK = 400, 60


def datasets(data_dir: Path = DEFAULT_DATA, *, quick: bool = False) -> list[dict[str, Any]]:
    """The recordings found under `data_dir` as dataset descriptions (JSON-able dicts)."""
    out: list[dict[str, Any]] = []
    uos = Path(data_dir) / "3dtk-nodding-sick"
    for path in sorted(uos.glob("scan*.3d"))[: 1 if quick else None]:
        out.append({"dataset": f"3dtk/{path.stem}", "format": "3dtk", "path": str(path)})
    carmen = Path(data_dir) / "carmen-sick-2d"
    for name in CARMEN_LOGS[: 2 if quick else None]:
        path = carmen / f"{name}-corrected.log.gz"
        if path.exists():
            out.append(
                {
                    "dataset": f"carmen/{name}",
                    "format": "carmen",
                    "path": str(path),
                    "max_scans": CARMEN_SCANS_QUICK if quick else CARMEN_SCANS,
                }
            )
    return out


@functools.lru_cache(maxsize=4)
def _load(fmt: str, path: str, max_scans: int | None) -> ScanBlock:
    if fmt == "3dtk":
        return load_3dtk_scan(path)
    return load_carmen_log(path, max_scans)


def load_dataset(desc: dict[str, Any]) -> tuple[ScanBlock, Mount]:
    """The ScanBlock of a dataset description and the mount that places its readings."""
    block = _load(desc["format"], desc["path"], desc.get("max_scans"))
    return block, THREEDTK_MOUNT if desc["format"] == "3dtk" else CARMEN_MOUNT


def depth_edges(ranges: np.ndarray, jump: float = EDGE_JUMP_M) -> np.ndarray:
    """(n_scans, n_beams) bool — valid readings with |Δρ| > `jump` to a valid beam neighbour.

    Parameters
    ----------
    ranges : (n_scans, n_beams) float — metres; NaN where no echo (never an edge, never a
        neighbour).
    jump : metres.
    """
    rho = np.asarray(ranges, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        step = np.abs(np.diff(rho, axis=1)) > jump  # NaN compares False
    edge = np.zeros(rho.shape, dtype=bool)
    edge[:, 1:] |= step
    edge[:, :-1] |= step
    return edge & np.isfinite(rho)


def unpack_keep(result: dict[str, Any]) -> np.ndarray:
    """(n_scans, n_beams) bool — the decisions a cell result carries packed (`run_cell`)."""
    n = int(np.prod(result["shape"]))
    return np.unpackbits(result["keep_packed"], count=n).astype(bool).reshape(result["shape"])
