"""The acting tools end to end against the simulated MBot (short runs), and their bad input."""

from __future__ import annotations

import json
import math

import pytest

from botlab.cli import main
from botlab.config import default_config
from botlab.control.calibration import load_calibration
from botlab.sim.motors import MotorModel


def _run(capsys, *argv: str) -> tuple[int, dict]:
    rc = main([*argv, "--json"])
    return rc, json.loads(capsys.readouterr().out)


def test_calibrate_recovers_the_simulated_motors(tmp_path, capsys):
    out = tmp_path / "cal.toml"
    rc, _ = _run(capsys, "calibrate", "--out", str(out), "--duty-step", "0.1", "--settle", "0.25",
                 "--measure", "0.25")
    assert rc == 0 and (tmp_path / "cal.png").stat().st_size > 0
    cal, cfg = load_calibration(out), default_config()
    radius = cfg.robot.wheel_diameter / 2
    for wheel in ("left", "right"):
        motor = MotorModel.from_config(cfg, wheel)
        for d, db, slope in (("forward", motor.dead_band_forward, motor.slope_forward),
                             ("backward", motor.dead_band_backward, motor.slope_backward)):
            fit = cal.fit(wheel, d)
            assert fit.slope == pytest.approx(1 / (slope * radius), rel=0.03)   # duty per (m/s)
            assert fit.intercept == pytest.approx(db, abs=0.01)


def test_calibrate_from_the_lab_tables(tmp_path, capsys, data_dir):
    t = data_dir / "calibration"
    rc, r = _run(capsys, "calibrate", "--from-table", str(t / "calibrationMotor1.txt"),
                 str(t / "calibrationMotor3.txt"), "--out", str(tmp_path / "lab.toml"))
    assert rc == 0 and r["table_polarity"] == {"left": -1, "right": 1}
    assert 0.7 < r["fits"]["left_forward"]["slope"] < 0.9


def test_step_test_forward(tmp_path, capsys):
    rc, r = _run(capsys, "step-test", "--forward", "0.5", "--turn", "", "--hold", "1.0",
                 "--plot-dir", str(tmp_path))
    assert rc == 0
    (step,) = r["steps"]
    assert step["rise_time"] < 0.15 and step["overshoot_percent"] < 10
    assert abs(step["steady_state_error"]) < 0.025 and abs(step["true_pose"]["steady_state_error"]) < 0.025
    assert (tmp_path / "step_forward_0p5.png").stat().st_size > 0


def test_drive_square_fast_lap_with_a_weak_wheel(capsys):
    # One lap at 0.8 m/s with a weak (slipping) left wheel: plain odometry loses its heading,
    # gyrodometry keeps it, and the robot (driven on gyrodometry) comes back to the start.
    rc, r = _run(capsys, "drive-square", "--speed", "0.8", "--turn-speed", "pi", "--laps", "1",
                 "--weak-wheel", "left", "--tolerance", "0.1")
    assert rc == 0 and r["collisions"] == 0
    assert r["final_true_error"]["distance"] < 0.1 and abs(r["final_true_error"]["heading_deg"]) < 5
    plain, gyro = r["odometry_vs_true"]["plain"], r["odometry_vs_true"]["gyro"]
    assert abs(plain["heading_deg"]) > 10 and abs(gyro["heading_deg"]) < 3
    assert gyro["distance"] < plain["distance"] / 3


def test_umbmark_recovers_a_planted_wheel_base(capsys):
    # One run each way is enough on a floor with less traction noise than the default (whose
    # scatter takes Borenstein's five runs each way: see the report's measurements).
    rc, r = _run(capsys, "--set", "sim.wheel_base_true=0.17", "--set", "sim.traction_noise=0.005", "umbmark",
                 "--runs", "1", "--speed", "0.4", "--turn-speed", "pi/2")
    assert rc == 0 and r["collisions"] == 0
    assert r["wheel_base"] == pytest.approx(0.17, rel=0.02)
    assert r["wheel_diameter_ratio"] == pytest.approx(1.0, abs=0.01)


def test_umbmark_from_measured_errors(tmp_path, capsys):
    alpha, L = math.radians(2.0), 1.0
    f = tmp_path / "errors.txt"
    f.write_text(f"# measured\ncw {-2 * L * alpha} {-2 * L * alpha}\nccw {-2 * L * alpha} {2 * L * alpha}\n")
    rc, r = _run(capsys, "umbmark", "--errors", str(f))
    assert rc == 0
    assert r["wheel_base"] == pytest.approx(0.155 * 90 / 88, rel=1e-6)


def test_drive_waypoints_through_the_maze(tmp_path, capsys):
    f = tmp_path / "wp.txt"
    f.write_text("0.6 0\n1.2 0\n1.2 0.6\n")   # the first cells of the built-in maze's tour
    rc, r = _run(capsys, "drive-waypoints", str(f), "--world", "maze")
    assert rc == 0 and r["collisions"] == 0 and r["final_true_error"] < 0.1


@pytest.mark.parametrize("argv,needle", [
    (["drive-waypoints", "{bad}"], "expected 'x y'"),
    (["umbmark", "--errors", "{bad}"], "expected 'cw|ccw x y'"),
    (["calibrate", "--from-table", "{bad}"], "expected 'duty speed"),
    (["calibrate", "--from-table", "/nonexistent.txt"], "no such calibration table"),
    (["drive-square", "--speed", "fast"], None),
])
def test_bad_input_is_one_line_and_status_2(tmp_path, capsys, argv, needle):
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2\nthree four\n")
    argv = [a.replace("{bad}", str(bad)) for a in argv]
    if needle is None:
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        return
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("botlab: error:") and needle in err and err.count("\n") == 1
