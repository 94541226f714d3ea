"""The virtual turret: caps, limits, trapezoid timing, pulses and backlash."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.turret import TurretError, VirtualTurret
from workbench.app.config import load_robot

DEG = math.radians


def test_uses_the_robot_config_limits() -> None:
    tu = VirtualTurret()
    cfg = load_robot().turret
    assert tu.limits.pan_max == pytest.approx(DEG(cfg.pan_max_deg))
    assert tu.limits.tilt_min == pytest.approx(DEG(cfg.tilt_min_deg))
    assert tu.limits.tilt_speed_max == pytest.approx(DEG(8.0))


def test_sweep_encoder_angles_respect_the_caps() -> None:
    tu = VirtualTurret()
    tu.move_to(pan=DEG(-150), tilt=DEG(-50))
    t0, t1 = tu.sweep("tilt", DEG(-50), DEG(15), DEG(8))
    tu.move_to(pan=DEG(150), tilt=DEG(-10))
    t = np.arange(0.0, tu.busy_until + 1.0, 0.005)
    pan, tilt = tu.encoder_at(t)
    window = 0.05  # s: speeds over 10 samples, so one 0.001 deg pulse adds <= 0.02 deg/s
    for angles, cap in ((pan, 16.0), (tilt, 8.0)):
        speed = np.degrees(np.abs(angles[10:] - angles[:-10])) / window
        assert speed.max() <= cap + 0.001 / window + 1e-9
        assert speed.max() > 0.99 * cap  # and the moves do reach the cap
    acc = np.degrees(np.diff(tilt, 2)) / 0.005**2
    assert np.abs(acc).max() <= 40.0 * 1.05 + 0.001 / 0.005**2  # accel_deg_s2 (+ a pulse)
    during = (t > t0 + 0.3) & (t < t1 - 0.3)
    rate = np.degrees(np.diff(tilt[during])) / 0.005
    assert rate.mean() == pytest.approx(8.0, rel=1e-3)
    assert np.degrees(pan.min()) == pytest.approx(-150.0) and np.degrees(
        pan.max()
    ) == pytest.approx(150.0)


def test_trapezoid_timing_known_answer() -> None:
    tu = VirtualTurret(tilt=DEG(-50))
    end = tu.move_to(tilt=DEG(15))
    # accel 40 deg/s^2 to 8 deg/s: 0.2 s and 0.8 deg each end, 63.4 deg cruise at 8 deg/s
    assert end == pytest.approx(0.4 + 63.4 / 8.0)
    short = VirtualTurret()
    assert short.move_to(pan=DEG(1.0)) == pytest.approx(2 * math.sqrt(1.0 / 40.0))  # triangle
    assert np.degrees(short.encoder_at(10.0)[0]) == pytest.approx(1.0)


def test_refused_commands_name_axis_value_and_limit() -> None:
    tu = VirtualTurret()
    with pytest.raises(
        TurretError,
        match=r"pan: target 160\.000 deg is outside the limit -150\.0 \.\.\. 150\.0 deg",
    ):
        tu.move_to(pan=DEG(160))
    with pytest.raises(
        TurretError, match=r"tilt: target -60\.000 deg is outside the limit -50\.0 \.\.\. 15\.0 deg"
    ):
        tu.sweep("tilt", DEG(-60), DEG(0), DEG(8))
    with pytest.raises(TurretError, match=r"tilt: speed 10\.000 deg/s exceeds the cap 8\.0 deg/s"):
        tu.move_to(tilt=0.0, tilt_speed=DEG(10))
    with pytest.raises(TurretError, match=r"pan: speed 20\.000 deg/s exceeds the cap 16\.0 deg/s"):
        tu.sweep("pan", 0.0, DEG(90), DEG(20))
    with pytest.raises(TurretError, match=r"pan: speed must be > 0 deg/s, got 0\.000 deg/s"):
        tu.move_to(pan=0.1, pan_speed=0.0)
    assert tu.busy_until == 0.0  # nothing refused was queued


def test_pulses_and_backlash() -> None:
    tu = VirtualTurret()
    tu.move_to(pan=DEG(10.00037))
    tu.move_to(pan=DEG(5.0))
    t = np.linspace(0.0, tu.busy_until, 2000)
    enc, _ = tu.encoder_at(t)
    true, _ = tu.angles_at(t)
    pulses = np.degrees(enc) / 0.001
    np.testing.assert_allclose(pulses, np.rint(pulses), atol=1e-6)
    assert np.degrees(enc[-1]) == pytest.approx(5.0)
    gap = np.degrees(true - enc)
    assert np.abs(gap).max() <= 0.005 + 1e-12  # half the 0.01 deg play
    # moving up the shaft trails below the motor; after the reversal it trails above
    t_turn = tu.segments("pan")[0][1]
    assert gap[(t > 0.5) & (t < t_turn)].max() == pytest.approx(-0.005)
    assert gap[-1] == pytest.approx(0.005)
