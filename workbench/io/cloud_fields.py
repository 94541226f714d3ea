"""What a cloud is to every cloud format: a dict of per-point fields `{name: (n_points,) array}`
with at least `x y z` (metres, world frame of eq. 5), as `workbench.cloud.block_to_cloud` makes
it. The shape check and the drop of non-finite points that every writer and Open3D call needs.
"""

from __future__ import annotations

import logging

import numpy as np

from workbench.io.errors import FormatError

__all__ = ["CloudFileError", "check_cloud", "finite_cloud", "finite_rows", "xyz_of"]

log = logging.getLogger(__name__)


class CloudFileError(FormatError):
    """A cloud file is malformed, or a cloud cannot be written in a format; names file and field."""


def check_cloud(cloud: dict[str, np.ndarray], where: str) -> int:
    """The number of points; raises CloudFileError when x, y or z is missing or a field's
    shape is not (n_points,)."""
    for axis in ("x", "y", "z"):
        if axis not in cloud:
            msg = (
                f"{where}: a cloud needs fields x, y, z; {axis!r} is missing (got {sorted(cloud)})"
            )
            raise CloudFileError(msg, field=axis)
    n = np.shape(cloud["x"])[0]
    for name, values in cloud.items():
        if np.shape(values) != (n,):
            msg = f"{where}: field {name!r} has shape {np.shape(values)}, expected ({n},)"
            raise CloudFileError(msg, field=name)
    return n


def xyz_of(cloud: dict[str, np.ndarray]) -> np.ndarray:
    """(n, 3) float64 x y z of a cloud dict."""
    return np.column_stack([cloud["x"], cloud["y"], cloud["z"]]).astype(np.float64)


def finite_rows(xyz: np.ndarray) -> np.ndarray:
    """(n,) bool — rows of `xyz` (n, 3) whose three coordinates are all finite."""
    return np.isfinite(np.asarray(xyz, np.float64)).all(axis=1)


def finite_cloud(
    cloud: dict[str, np.ndarray], *, where: str = "cloud"
) -> tuple[dict[str, np.ndarray], int]:
    """The cloud without its points whose x, y or z is NaN or inf, and how many were dropped.

    An organized PCD read back has a NaN point for every reading without a return; those (and
    any other non-finite point) must not reach Open3D (it segfaults or hangs), laspy (the offset
    becomes NaN) or a writer. A drop is logged at INFO with `where`.
    """
    ok = finite_rows(xyz_of(cloud))
    dropped = int(ok.size - ok.sum())
    if dropped == 0:
        return cloud, 0
    log.info("%s: dropped %d of %d points with a non-finite x, y or z", where, dropped, ok.size)
    return {k: np.asarray(v)[ok] for k, v in cloud.items()}, dropped
