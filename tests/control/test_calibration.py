"""Calibration fits, the calibration file, and the lab's measured tables."""

from __future__ import annotations

import numpy as np
import pytest

from botlab.config import default_config
from botlab.control.calibration import (
    CalibrationError,
    MotorCalibration,
    MotorFit,
    fit_sweep,
    fit_tables,
    load_calibration,
    read_table,
    save_calibration,
)


def test_fit_recovers_a_line_with_a_dead_band():
    duty = np.linspace(0, 1, 26)
    speed = np.where(duty > 0.12, (duty - 0.1) / 0.8, 0.0)
    fit = fit_sweep(duty, speed)
    assert fit.slope == pytest.approx(0.8)
    assert fit.intercept == pytest.approx(0.1)
    assert fit.dead_band == pytest.approx(duty[duty <= 0.12].max())
    assert fit.speed(0.05) == 0.0
    assert fit.speed(fit.duty(0.5)) == pytest.approx(0.5)


def test_fit_uses_magnitudes_for_the_backward_direction():
    duty = -np.linspace(0.2, 1, 9)
    fit = fit_sweep(duty, duty * 1.2 + 0.1)
    assert fit.slope == pytest.approx(1 / 1.2)


@pytest.mark.parametrize("duty,speed", [([0.1, 0.2], [0.0, 0.0]), ([0.1, 0.2, 0.3], [0.0, 0.0, 0.1])])
def test_fit_refuses_sweeps_that_did_not_move(duty, speed):
    with pytest.raises(CalibrationError):
        fit_sweep(duty, speed)


def test_feedforward_sign_and_direction():
    f, b = MotorFit(0.8, 0.1, 0.1), MotorFit(0.9, 0.12, 0.1)
    cal = MotorCalibration(f, b, f, b)
    assert cal.feedforward("left", 0.5) == pytest.approx(0.5)
    assert cal.feedforward("left", -0.5) == pytest.approx(-(0.12 + 0.45))
    assert cal.feedforward("right", 0.0) == 0.0


def test_file_round_trip(tmp_path):
    cal = MotorCalibration(MotorFit(0.8, 0.1, 0.11), MotorFit(0.81, 0.09, 0.1),
                           MotorFit(0.79, 0.12, 0.13), MotorFit(0.82, 0.11, 0.12), source='sweep "a"')
    path = save_calibration(cal, tmp_path / "cal.toml")
    back = load_calibration(path)
    for w in ("left", "right"):
        for d in ("forward", "backward"):
            assert back.fit(w, d).slope == pytest.approx(cal.fit(w, d).slope, abs=1e-6)
            assert back.fit(w, d).intercept == pytest.approx(cal.fit(w, d).intercept, abs=1e-6)
    assert back.source == cal.source


def test_packaged_default_loads():
    cal = load_calibration()
    assert all(0.3 < cal.fit(w, d).slope < 2.0 for w in ("left", "right") for d in ("forward", "backward"))


@pytest.mark.parametrize("text,needle", [
    ("[right.forward]\nslope = 1\n", r"missing table \[left.forward\]"),
    ("not toml = = 1", "not valid TOML"),
])
def test_bad_files_name_the_problem(tmp_path, text, needle):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(CalibrationError, match=needle):
        load_calibration(p)


def test_bad_value_names_the_key(tmp_path):
    text = load_calibration().to_toml().replace("slope = ", "slope = -", 1)
    p = tmp_path / "neg.toml"
    p.write_text(text)
    with pytest.raises(CalibrationError, match=r"\[left.forward\] slope"):
        load_calibration(p)


def test_missing_file():
    with pytest.raises(CalibrationError, match="no such calibration file"):
        load_calibration("/nonexistent/cal.toml")


def test_lab_tables_fit(data_dir):
    d = default_config().robot.wheel_diameter
    t1, t3 = data_dir / "calibration/calibrationMotor1.txt", data_dir / "calibration/calibrationMotor3.txt"
    duty, _, polarity = read_table(t1, d)
    assert polarity == -1 and duty.size == 26
    cal, samples = fit_tables([t1, t3], d)
    # Both motors: a dead band near 0.1 duty, then about 250 RPM (1.1 m/s at 84 mm) at full duty.
    for w in ("left", "right"):
        fit = cal.fit(w, "forward")
        assert 0.05 < fit.intercept < 0.15 and 0.05 < fit.dead_band < 0.15
        assert fit.speed(1.0) == pytest.approx(250 * np.pi * d / 60, rel=0.05)
        resid = samples[w]["duty"] - np.array([fit.duty(s) for s in samples[w]["speed"]])
        assert np.abs(resid[samples[w]["speed"] > 0.1]).max() < 0.02
    assert samples["right"]["polarity"] == 1


def test_bad_table_names_the_line(tmp_path):
    p = tmp_path / "t.txt"
    p.write_text("Duty Speed Current\n0.1 0 1\n0.2 x 1\n")
    with pytest.raises(CalibrationError, match=r"t.txt:3"):
        read_table(p, 0.084)
