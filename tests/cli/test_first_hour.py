"""What a new user meets first: global options anywhere, "did you mean", help without %%,
the lab's real log with no flags, outputs in the current folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from botlab.cli import _commands as command_parsers, build_parser, main
from tests.cli.test_help import _commands


def _json(capsys, argv: list[str]):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("argv", [
    ["--set", "slam.num_particles=7", "config", "--json"],
    ["config", "--set", "slam.num_particles=7", "--json"],
    ["--json", "config", "--set=slam.num_particles=7"],
    ["--set", "slam.num_particles=3", "config", "--set", "slam.num_particles=7", "--json"],
])
def test_global_options_go_before_or_after_the_command(capsys, argv):
    assert _json(capsys, argv)["slam"]["num_particles"] == 7


def test_config_file_after_the_command(capsys, tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[slam]\nnum_particles = 9\n")
    assert _json(capsys, ["config", "--config", str(f), "--json"])["slam"]["num_particles"] == 9


def test_every_command_has_json():
    for parser in command_parsers(build_parser()):
        assert any("--json" in a.option_strings for a in parser._actions), parser.prog


def test_node_json_says_what_it_published(capsys):
    r = _json(capsys, ["node", "motion_controller", "--url", "memq://", "--duration", "0.3", "--json"])
    assert r["node"] == "motion_controller" and r["seconds"] >= 0.3 and isinstance(r["published"], dict)


def test_an_unknown_config_key_gets_a_did_you_mean(capsys):
    assert main(["config", "--set", "slam.particles=200"]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "did you mean slam.num_particles" in err


def test_no_help_text_prints_a_doubled_percent(capsys):
    for cmd in _commands(build_parser()):
        with pytest.raises(SystemExit):
            main([*cmd, "--help"])
        assert "%%" not in capsys.readouterr().out, cmd


def test_the_labs_real_log_needs_no_flags(data_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    log = str(data_dir / "logs" / "maebot_convex.log")
    before = sorted(p.name for p in (data_dir / "logs").iterdir())
    mapped = _json(capsys, ["slam", log, "--mode", "mapping-only", "--png", "m.png", "--json"])
    assert mapped["aliases"] == {"RPLIDAR_LASER": "LIDAR", "SLAM_POSE": "TRUE_POSE"}
    assert "slam_rms_position_m" not in mapped and mapped["slam_error"].startswith("not measured")
    assert mapped["map"] == "maebot_convex_slam.map" and (tmp_path / "maebot_convex_slam.map").is_file()
    assert (tmp_path / "m.png").is_file()
    assert sorted(p.name for p in (data_dir / "logs").iterdir()) == before     # nothing beside the log
    assert main(["slam", log, "--mode", "mapping-only"]) == 0
    out = capsys.readouterr().out
    assert "read RPLIDAR_LASER as LIDAR, SLAM_POSE as TRUE_POSE" in out and "RMS 0.0000" not in out


def test_no_aliases_reads_the_log_as_it_is(data_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["slam", str(data_dir / "logs" / "maebot_convex.log"), "--mode", "mapping-only",
                 "--no-aliases"]) == 2
    assert "no LIDAR channel" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    ["explore", "--world", "maze:1:2x2", "--no-log"],
    ["sim", "--world", "square", "--drive", "square", "--host", "0.0.0.0"],
])
def test_gui_prints_its_address_and_serves_the_final_state_until_ctrl_c(tmp_path, argv):
    import re
    import signal
    import subprocess
    import sys
    import urllib.request

    proc = subprocess.Popen([sys.executable, "-m", "botlab", *argv, "--gui", "--port", "0", "--speed-up", "50",
                             *(["--out", str(tmp_path / "run")] if argv[0] == "explore" else [])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        url = None
        lines = []
        for line in proc.stderr:
            lines.append(line)
            if m := re.search(r"GUI at (http://\S+)", line):
                url = m.group(1)
            if "keeps serving the final map" in line:
                break
        assert url and "mission completed" in lines[-1], lines
        assert ("?token=" in url) == ("0.0.0.0" in argv)
        with urllib.request.urlopen(url.replace("0.0.0.0", "127.0.0.1"), timeout=10) as page:
            assert page.status == 200                  # still serving after the mission
        proc.send_signal(signal.SIGINT)
        # the page request may have started compiling the planner's kernels (a cold cache): the
        # command ends once that is done
        assert proc.wait(timeout=180) == 0
    finally:
        proc.kill()


def test_drive_waypoints_needs_a_file_or_the_tour(capsys):
    assert main(["drive-waypoints"]) == 2
    assert "give a waypoint FILE or --tour" in capsys.readouterr().err


def test_umbmark_gives_the_scatter_of_its_correction():
    from botlab.control.umbmark import umbmark

    one = umbmark([(0.01, 0.02)], [(0.0, 0.01)], 1.0, 0.155, 0.084)
    assert one.wheel_base_sigma is None
    rng = np.random.default_rng(0)
    cw, ccw = rng.normal(0, 0.1, (5, 2)), rng.normal(0, 0.1, (5, 2))
    many = umbmark(cw, ccw, 1.0, 0.155, 0.084)
    # the scatter of the runs is about 0.1 m per coordinate: sigma_alpha = 0.1 / sqrt(5) * 2 / 8
    assert 0.3 < many.wheel_base_sigma / (0.155 * 0.1 / 5 ** 0.5 * 2 / 8 / (np.pi / 2)) < 3
