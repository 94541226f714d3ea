"""A reconnect puts back the session's settings when the LMS was re-powered mid-stream: the
virtual LMS291 back at power-on (9600 baud, values on request) and, for a unit reset to factory
settings or swapped, without real-time indices, in cm, at 180°/1°."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.lms2xx.client import LMS2xx
from drivers.lms2xx.device import DEFAULT_CONFIG
from drivers.lms2xx.virtual import VirtualLMS291


@pytest.mark.parametrize("factory", [False, True], ids=["eeprom-kept", "factory-settings"])
def test_a_re_powered_lms_is_set_up_again(factory: bool) -> None:
    with VirtualLMS291(paced=True, config=DEFAULT_CONFIG, variant=(180, 1.0)) as dev:
        port = dev.serve_pty()
        with LMS2xx(
            port, baud=500000, fov_deg=180, res_deg=0.5, units="mm", reconnect_timeout=20.0
        ) as lms:
            assert dev.config.realtime_indices and dev.units == "mm" and dev.variant == (180, 0.5)
            writes = dev.counters.config_writes
            blocks = []
            for block in lms.stream(70):
                blocks.append(block)
                if len(blocks) == 20:
                    if factory:
                        dev.power_cycle(config=DEFAULT_CONFIG, variant=(180, 1.0))
                    else:
                        dev.power_cycle()
                    assert dev.baud == 9600 and not dev.streaming
            c = lms.counters
        # the device runs as the session asked again: 500 kbaud, indices, mm, 180°/0.5°
        assert dev.baud == 500000
        assert dev.config.realtime_indices and dev.units == "mm" and dev.variant == (180, 0.5)
        assert c.settings_restored == (1 if factory else 0)
        # the EEPROM is written again only when it lost the settings
        assert dev.counters.config_writes - writes == (1 if factory else 0)
    after = blocks[20:]
    assert all(b.n_beams == 361 and b.meta["units"] == "mm" for b in blocks)
    assert all(b.meta["scan_index"] is not None for b in after)
    t = np.array([b.t[0] for b in blocks])
    assert (np.diff(t) > 0).all()  # no duplicated or reordered scan across the re-power
    # in mm: the room's ranges to the millimetre, never cm values read as mm
    assert np.nanmax(np.concatenate([b.ranges[0] for b in after])) < 8.2
    assert np.nanmedian(np.concatenate([b.ranges[0] for b in after])) > 1.0
