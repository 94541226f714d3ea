"""manifest.json is standard JSON (no NaN) and readable by everyone, like the other outputs."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np

from workbench.io.manifest import Manifest


def _strict(text: str):
    def refuse(name: str):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def test_manifest_is_strict_json_and_mode_0644(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        m = Manifest(tmp_path, "filter")
        m.results["scores"] = {
            "garbled_removed": float("nan"),
            "ratio": np.float64(np.inf),
            "f1": np.float32(0.5),
            "cells": np.array([3, 4]),
            "where": tmp_path,
        }
        path = m.write()
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    doc = _strict(path.read_text())
    scores = doc["results"]["scores"]
    assert scores == {
        "garbled_removed": None,
        "ratio": None,
        "f1": 0.5,
        "cells": [3, 4],
        "where": str(tmp_path),
    }
    assert not any(name.startswith(".") for name in os.listdir(tmp_path))  # no temporary left
    # a later command merging into the run keeps it strict
    m2 = Manifest(tmp_path, "report")
    m2.results["more"] = {"x": math.nan}
    _strict(m2.write().read_text())
