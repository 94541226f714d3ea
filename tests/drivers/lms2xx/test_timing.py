"""The mirror timing shared by the client, the virtual device and the simulator."""

import numpy as np
import pytest

from drivers.lms2xx.timing import beam_layout


def test_half_degree_scan_is_two_interlaced_turns() -> None:
    lay = beam_layout(180, 0.5)
    assert lay.n_beams == 361 and lay.n_turns == 2
    np.testing.assert_allclose(np.rad2deg(lay.angles[[0, 1, 180, 360]]), [-90, -89.5, 0, 90])
    assert (lay.turn[::2] == 0).all() and (lay.turn[1::2] == 1).all()
    rot = 1 / 75
    # the half-degree beams are measured one rotation (13.33 ms) after their neighbours
    assert lay.beam_time[1] - lay.beam_time[0] == pytest.approx(rot + 0.5 / 360 * rot)
    assert lay.beam_time[360] == pytest.approx(180 / 360 * rot)
    assert lay.scan_period == pytest.approx(2 / 75)


def test_one_degree_scan_is_one_turn_in_angle_order() -> None:
    lay = beam_layout(180, 1.0)
    assert lay.n_beams == 181 and (np.diff(lay.beam_time) > 0).all()


def test_bad_variant() -> None:
    with pytest.raises(ValueError, match="resolution must be"):
        beam_layout(180, 0.3)
