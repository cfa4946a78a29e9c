"""Slip detection: the wheels' heading change against the gyro's."""

from __future__ import annotations

from botlab.control.slip import SlipDetector

WHEEL_BASE = 0.155
STEP_US = 20_000   # 50 Hz firmware


def drive(det: SlipDetector, steps: int, t0: int, v: float, w: float, lost_left: float = 0.0) -> list[bool]:
    """Steps of driving at v (m/s), w (rad/s) by the gyro; the left wheel's encoder reports
    ``lost_left`` more of its travel than the ground took (a slipping wheel spins on)."""
    out = []
    dt = STEP_US * 1e-6
    for k in range(steps):
        det.on_gyro(w)
        ds_l = (v - w * WHEEL_BASE / 2) * dt
        ds_r = (v + w * WHEEL_BASE / 2) * dt
        out.append(det.on_wheels(t0 + k * STEP_US, ds_l / (1.0 - lost_left), ds_r))
    return out


def test_wheels_that_agree_with_the_gyro_do_not_slip():
    det = SlipDetector(WHEEL_BASE, threshold=0.03, window=0.2, hold=1.0)
    assert not any(drive(det, 200, 0, 0.3, 0.0)) and not any(drive(det, 200, 4_000_000, 0.0, 1.5))
    assert det.detections == 0


def test_a_slipping_wheel_is_seen_and_held_then_forgotten():
    det = SlipDetector(WHEEL_BASE, threshold=0.03, window=0.2, hold=1.0)
    drive(det, 50, 0, 0.3, 0.0)
    seen = drive(det, 10, 1_000_000, 0.3, 0.0, lost_left=0.5)     # 0.2 s, half the travel lost
    assert any(seen) and det.detections == 1
    after = drive(det, 100, 1_200_000, 0.3, 0.0)
    assert after[0] and after[40] and not after[-1]                # held 1 s, then not slipping
    assert det.detections == 1
