"""``botlab report --quick`` end to end, and the benchmark tables' formatting."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from PIL import Image

from botlab.bench.common import Timings, figure, result, rows, to_markdown
from botlab.cli import main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# Every figure the lab report asks for (and beyond the lab): a quick report must draw them all.
EXPECTED = {
    "calibration.png", "steps_x.png", "steps_heading.png", "square_paths.png", "square_velocity.png",
    "arena_map.png", "arena_pose_error.png", "pf_update_times.png", "square_particles.png",
    "slam_block_diagram.png", "astar_driven.png", "astar_timing.png", "explore_map.png",
    "explore_coverage.png", "localization_particles.png",
}
EXPECTED_TABLES = ("Controller parameters", "Step responses", "SLAM RMS error", "Particle-filter update times",
                   "A* timing statistics", "Exploration summary", "Global localization summary",
                   "Benchmark: pf", "Benchmark: mapping")


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = main(["report", "--out", str(out), "--quick", "--json"])
    return status, json.loads(buf.getvalue()), out


def test_quick_report_draws_every_figure_as_a_real_png(quick_report):
    status, summary, out = quick_report
    failed = [s for s in summary["steps"] if "error" in s]
    assert status == 0 and summary["ok"], failed
    assert EXPECTED <= set(summary["figures"])
    page = (out / "index.html").read_text()
    for name in summary["figures"]:
        path = out / name
        assert path.read_bytes()[:8] == PNG_SIGNATURE, name
        with Image.open(path) as im:
            im.verify()
            assert im.size[0] > 200 and im.size[1] > 200, name
        assert f'src="{name}"' in page, name


def test_quick_report_page_has_the_tables_and_commands(quick_report):
    _, summary, out = quick_report
    page = (out / "index.html").read_text()
    for title in EXPECTED_TABLES:
        assert title in page, title
    assert page.count("made by:") >= len(summary["figures"]) + summary["tables"]
    assert "botlab report --out" in page and "--quick" in page
    bench = json.loads((out / "benchmarks.json").read_text())
    assert {r["bench"] for r in bench["results"]} == {"pf", "mapping"}
    assert (out / "data" / "obstacle_arena.log").stat().st_size > 0


def test_report_refuses_a_file_as_out(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["report", "--out", str(f), "--quick"]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_bench_rows_give_peer_ratios_and_markdown():
    peer = figure("peer", [4.0, 4.0], "ms")
    res = result("demo", [figure("ours", [1.0, 2.0, 3.0], "ms", peers={"peer": peer}),
                          figure("count", [20000.0], "particles")])
    r = rows(res)
    assert r[0][:5] == ["ours", "2", "ms", "1.5-2.5", "3"]
    assert r[0][5] == "" and r[0][6] == "peer: 4 ms (2x ours)"
    assert r[1][1] == "20,000" and r[1][6] == ""
    timed = figure("timed", Timings(np.array([3.0, 3.0]), np.array([1.0, 1.0])), "ms",
                   peers={"peer": figure("peer", Timings(np.array([9.0]), np.array([4.0])), "ms")})
    assert timed["median"] == 1.0 and timed["wall"]["median"] == 3.0 and timed["clock"] == "process cpu"
    assert rows(result("t", [timed]))[0][5:] == ["3", "peer: 4 ms (4x ours)"]
    md = to_markdown({"bench": "all", "results": [res]})
    assert md.startswith("### demo") and "| ours | 2 | ms |" in md
