"""Make tests/data/recording_v1.mcap: a recording in the first format (workbench-recording/1).

Run once with the code of main at 85b98dc (the last commit that wrote this format):
    cd /work/main && PYTHONPATH=/work/main python /path/to/make_old_recording.py OUT_DIR
It writes recording_v1.mcap (4 scans of a virtual LMS291 with telegrams, then 6 scans of the
yard simulator with pose and turret, LaserScan only) and recording_v1.npz, what that code
read back from it (t, ranges, pan, tilt, pose of every scan), for
tests/drivers/recording/test_recording_ros.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from drivers.lms2xx.client import LMS2xx
from drivers.lms2xx.virtual import VirtualLMS291
from drivers.recording import Recorder, read_recording
from drivers.url import open_source


def main() -> None:
    out = Path(sys.argv[1])
    path = out / "recording_v1.mcap"
    with Recorder(path, metadata={"made_by": "tests/data/make_old_recording.py"}) as rec:
        with VirtualLMS291(paced=False, seed=5) as dev:
            port = dev.serve_pty()
            with LMS2xx(port, baud=500000) as lms:
                last = 0.0
                for block in lms.stream(4):
                    rec.write(block, telegram=lms.last_telegram, measuring_mode=lms.measuring_mode)
                    last = float(block.t[-1])
        with open_source("sim://configs/scenes/yard.toml") as scans:
            for k, block in enumerate(scans):
                rec.write(block.replace(t=block.t + last + 1.0))
                if k == 5:
                    break
    back = list(read_recording(path))
    np.savez_compressed(
        out / "recording_v1.npz",
        t=np.concatenate([b.t for b in back]),
        ranges=np.concatenate([b.ranges for b in back]),
        pan=np.concatenate([b.pan for b in back]),
        tilt=np.concatenate([b.tilt for b in back]),
        pose=np.concatenate([b.poses() for b in back]),
        has_codes=np.array([b.codes is not None for b in back]),
    )


if __name__ == "__main__":
    main()
