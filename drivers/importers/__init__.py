"""Importers for peers' public laser formats: 3DTK "uos" nodding scans and CARMEN logs.

Both become `ScanBlock`s in our conventions (DESIGN.md §2–3), so every filter, map and export
runs on real recordings. The 3DTK importer recovers each scan line's tilt and every beam's
range and angle from the points, so eq. (1)–(3) with `THREEDTK_MOUNT` rebuild them exactly.
One module per format (`threedtk`, `carmen`); `errors` holds their one error base.
"""

from __future__ import annotations

from drivers.importers.carmen import (
    CARMEN_MAX_BEAMS,
    CARMEN_MAX_BYTES,
    CARMEN_MAX_LINE,
    CARMEN_MESSAGES,
    CARMEN_MOUNT,
    SICK_CM_CODE_MIN_M,
    carmen_angles,
    load_carmen_log,
)
from drivers.importers.errors import CarmenError, RecordingImportError, ThreeDTKError
from drivers.importers.threedtk import (
    LMS_SCAN_PERIOD_S,
    THREEDTK_MOUNT,
    THREEDTK_NO_RETURN_M,
    load_3dtk_pose,
    load_3dtk_scan,
    pose_from_3dtk,
    robot_to_threedtk,
    save_3dtk_scan,
    threedtk_to_robot,
)

__all__ = [
    "CARMEN_MAX_BEAMS",
    "CARMEN_MAX_BYTES",
    "CARMEN_MAX_LINE",
    "CARMEN_MESSAGES",
    "CARMEN_MOUNT",
    "LMS_SCAN_PERIOD_S",
    "SICK_CM_CODE_MIN_M",
    "THREEDTK_MOUNT",
    "THREEDTK_NO_RETURN_M",
    "CarmenError",
    "RecordingImportError",
    "ThreeDTKError",
    "carmen_angles",
    "load_3dtk_pose",
    "load_3dtk_scan",
    "load_carmen_log",
    "pose_from_3dtk",
    "robot_to_threedtk",
    "save_3dtk_scan",
    "threedtk_to_robot",
]
