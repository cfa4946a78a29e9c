"""botlab evaluate: specs, statistics, resumable runs in worker processes and on a local Ray."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from botlab.cli import main
from botlab.config import default_config
from botlab.errors import BotlabError
from botlab.missions import evaluate as ev

# Short runs: a few simulated seconds of exploration (they time out, which is a result too).
SHORT_S = 3.0


def test_seed_and_world_specs_expand():
    assert ev.parse_seeds("0-4,7,3,10-11") == [0, 1, 2, 3, 4, 7, 10, 11]
    assert ev.parse_worlds("maze:2-4:4x4,hexagon") == ["maze:2:4x4", "maze:3:4x4", "maze:4:4x4", "hexagon"]
    assert ev.parse_worlds("maze:0-1:near0.1-0.15") == ["maze:0:near0.1-0.15", "maze:1:near0.1-0.15"]
    assert ev.parse_faults("none,slip+kidnap") == ["none", "slip+kidnap"]


@pytest.mark.parametrize("kind, text, message", [
    ("seeds", "0-", "'0-' is not an integer or a range A-B"),
    ("seeds", "5-1", "range '5-1' runs backwards"),
    ("seeds", "1,,2", "no empty item"),
    ("worlds", "maze:9-3", "must run upwards"),
    ("worlds", "moon", "unknown world 'moon'"),
    ("faults", "none,slipp", "unknown fault 'slipp'"),
])
def test_bad_specs_name_the_problem(kind, text, message):
    parse = {"seeds": ev.parse_seeds, "worlds": ev.parse_worlds, "faults": ev.parse_faults}[kind]
    with pytest.raises(BotlabError, match=message):
        parse(text)


def test_localize_refuses_faults_it_cannot_take():
    assert ev.parse_faults("slip", "localize") == ["slip"]
    with pytest.raises(BotlabError, match="not available for the localize mission"):
        ev.parse_faults("kidnap", "localize")


def test_wilson_interval_matches_the_closed_form_and_covers():
    lo, hi = ev.wilson(45, 50)
    assert (round(lo, 4), round(hi, 4)) == (0.7864, 0.9565)  # Wilson 1927, z = 1.96
    assert ev.wilson(0, 10)[0] == 0.0 and ev.wilson(10, 10)[1] == pytest.approx(1.0)
    # coverage of the 95 % interval at p = 0.9, n = 50 over many binomial draws
    rng = np.random.default_rng(0)
    ks = rng.binomial(50, 0.9, 4000)
    cover = np.mean([lo <= 0.9 <= hi for lo, hi in (ev.wilson(int(k), 50) for k in ks)])
    assert 0.92 < cover < 0.98


def test_bootstrap_median_interval_contains_the_median_and_is_seeded():
    v = np.random.default_rng(1).exponential(1.0, 101)
    med, lo, hi = ev.bootstrap_median(v)
    assert med == pytest.approx(np.median(v)) and lo <= med <= hi
    assert ev.bootstrap_median(v) == (med, lo, hi)
    assert all(math.isnan(x) for x in ev.bootstrap_median([None, math.inf]))


def _record(fault, success, coverage, recovered=None):
    r = {"job": {"mission": "explore", "world": "w", "seed": 0, "fault": fault},
         "status": "completed" if success else "failed", "success": success,
         "summary": {"collisions": 0, "coverage": coverage, "map_accuracy": 0.99, "home_error_true_m": 0.02,
                     "sim_seconds": 100.0, "wall_seconds": 10.0}, "faults": {}}
    if recovered is not None:
        r["recovered"] = recovered
        r["faults"] = {"kidnap": {"recovered_after_s": 4.0 if recovered else None}}
    return r


def test_summary_rows_and_table():
    results = {ev.Job("explore", "w", i, "none"): _record("none", i != 0, 0.9 + i / 100) for i in range(5)}
    results.update({ev.Job("explore", "w", i, "kidnap"): _record("kidnap", True, 1.0, i < 4) for i in range(5)})
    rows = ev.summarize(results)
    none, kidnap = rows
    assert none["success"]["k"] == 4 and none["completed"]["n"] == 5
    assert none["coverage"]["median"] == pytest.approx(0.92)
    assert "recovered" not in none and kidnap["recovered"]["k"] == 4
    assert kidnap["recovery_s"]["median"] == 4.0
    table = ev.table_markdown(rows)
    assert "| none | 5 | 4/5 [" in table and "Wilson" in table


def test_runs_are_resumable_and_a_changed_setting_reruns(tmp_path):
    cfg = default_config()
    jobs = [ev.Job("explore", "maze:1:4x4", s, "none") for s in (0, 1)]
    ran = []
    first = ev.run_jobs(jobs, cfg, SHORT_S, tmp_path, workers=1, on_result=lambda j, r: ran.append(j))
    assert ran == jobs and all(r["status"] == "timed out" for r in first.values())
    files = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert files == [f"{j.key}.json" for j in jobs]  # no temporary file left behind
    ran.clear()
    again = ev.run_jobs(jobs, cfg, SHORT_S, tmp_path, workers=1, on_result=lambda j, r: ran.append(j))
    assert ran == [] and again == first
    (tmp_path / "runs" / f"{jobs[1].key}.json").write_text('{"settings_hash": "trunc')  # a torn file
    ev.run_jobs(jobs, cfg, SHORT_S, tmp_path, workers=1, on_result=lambda j, r: ran.append(j))
    assert ran == [jobs[1]]
    ran.clear()
    ev.run_jobs(jobs, cfg.replace(slam={"num_particles": 300}), SHORT_S, tmp_path, workers=1,
                on_result=lambda j, r: ran.append(j))
    assert ran == jobs


def test_a_crashing_run_is_recorded_not_raised(tmp_path):
    cfg = default_config().replace(faults={"lose_channels": "NOPE", "lose_probability": 0.5})
    rec = ev.run_jobs([ev.Job("explore", "maze:1:4x4", 0, "none")], cfg, SHORT_S, tmp_path)
    (r,) = rec.values()
    assert r["status"] == "error" and "unknown channel 'NOPE'" in r["error"] and r["success"] is False


def test_evaluate_command_in_two_worker_processes(tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["evaluate", "--worlds", "maze:1:4x4", "--seeds", "0-1", "--faults", "none,lidar_dropout",
            "--time-limit", str(SHORT_S), "--workers", "2", "--out", str(out), "--json"]
    assert main(argv) == 1  # short runs time out: not a success
    s = json.loads(capsys.readouterr().out)
    assert s["runs"] == 4 and s["resumed"] == 0 and not s["errors"]
    assert [r["fault"] for r in s["rows"]] == ["none", "lidar_dropout"]
    assert (out / "table.md").read_text().startswith("| fault |")
    rec = json.loads((out / "runs" / "explore__maze_1_4x4__lidar_dropout__s0.json").read_text())
    assert rec["faults"]["lidar"]["scans_lost"] > 0
    assert main(argv) == 1
    assert json.loads(capsys.readouterr().out)["resumed"] == 4


def test_evaluate_on_a_local_ray(tmp_path):
    pytest.importorskip("ray")
    jobs = [ev.Job("explore", "maze:1:4x4", 0, "none")]
    got = ev.run_jobs(jobs, default_config(), SHORT_S, tmp_path, workers=1, ray_address="local")
    assert got[jobs[0]]["status"] == "timed out"
    assert (tmp_path / "runs" / f"{jobs[0].key}.json").is_file()


def test_evaluate_command_bad_input_exits_2(capsys):
    assert main(["evaluate", "--worlds", "maze:1:4x4", "--seeds", "x"]) == 2
    assert "--seeds 'x'" in capsys.readouterr().err
    assert main(["evaluate", "--worlds", "maze:1:4x4", "--workers", "0"]) == 2


def test_a_localization_job_gives_its_table_row(tmp_path):
    cfg = default_config().replace(slam={"global_particles": 3000})
    jobs = [ev.Job("localize", "hexagon", 0, "slip")]
    got = ev.run_jobs(jobs, cfg, 2.0, tmp_path)
    (row,) = ev.summarize(got)
    assert row["mission"] == "localize" and row["errors"] == 0 and row["converged"]["n"] == 1
    assert "| slip | 1 |" in ev.table_markdown([row])


# ----- worker processes that die ------------------------------------------------------------

def _children(pid: int) -> dict[int, str]:
    """Child processes of ``pid``: pid -> command line."""
    import os

    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{d}/cmdline", "rb") as fh:
                cmd = fh.read().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue
        if ppid == pid:
            out[int(d)] = cmd
    return out


def _workers(pid: int) -> list[int]:
    return [p for p, cmd in _children(pid).items() if "spawn_main" in cmd and "resource_tracker" not in cmd]


def _start_evaluation(out, seeds: str, time_limit: float):
    import subprocess
    import sys

    argv = [sys.executable, "-m", "botlab", "evaluate", "--worlds", "maze:1:4x4", "--seeds", seeds,
            "--time-limit", str(time_limit), "--workers", "2", "--out", str(out), "--json"]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait(cond, timeout: float = 300.0) -> None:
    import time

    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout
        time.sleep(0.1)


def test_evaluate_survives_a_sigkilled_worker(tmp_path):
    """One of two workers is SIGKILLed mid-run: its job runs again, the other worker's runs are
    kept, and every run is recorded."""
    import os
    import signal

    out = tmp_path / "ev"
    proc = _start_evaluation(out, "0-5", 8.0)
    try:
        _wait(lambda: len(_workers(proc.pid)) == 2 and (out / "runs").is_dir()
              and len(list((out / "runs").glob("*.json"))) >= 1)
        victim = _workers(proc.pid)[0]
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stderr  # short runs time out: not a success, but all ran
    assert "Traceback" not in stderr
    s = json.loads(stdout)
    assert s["runs"] == 6 and not s["errors"]
    assert len(list((out / "runs").glob("*.json"))) == 6
    assert all(json.loads(p.read_text())["status"] != "error" for p in (out / "runs").glob("*.json"))


def test_killing_the_evaluation_ends_its_workers(tmp_path):
    import os
    import signal

    proc = _start_evaluation(tmp_path / "ev", "0-9", 60.0)
    try:
        _wait(lambda: len(_workers(proc.pid)) == 2)
        children = list(_children(proc.pid))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    _wait(lambda: not any(os.path.exists(f"/proc/{c}") and open(f"/proc/{c}/stat").read().split()[2] != "Z"
                          for c in children), timeout=30)
