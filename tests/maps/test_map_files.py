"""Occupancy grid: the lab's .map format byte for byte, ROS and PNG maps, and bad map files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from botlab.cli import main
from botlab.maps.files import load_grid, save_grid
from botlab.maps.grid import MapFileError, OccupancyGrid


def _all_maps(data_dir):
    maps = sorted(data_dir.rglob("*.map"))
    assert len(maps) >= 22
    return maps


def test_every_lab_map_loads_and_writes_back_byte_identical(data_dir, tmp_path):
    for path in _all_maps(data_dir):
        grid = OccupancyGrid.load_map(path)
        out = tmp_path / path.name
        grid.save_map(out)
        assert out.read_bytes() == path.read_bytes(), path
        assert grid.cells.dtype == np.int8 and grid.cells.shape == (grid.height, grid.width)


def test_a_modified_grid_is_written_in_the_lab_layout(data_dir, tmp_path):
    grid = OccupancyGrid.load_map(data_dir / "astar" / "wide.map")
    grid.cells[0, 0] = 5
    grid.save_map(tmp_path / "w.map")
    lines = (tmp_path / "w.map").read_text().split("\n")
    assert lines[0] == "-7.5 -7.5 300 300 0.05"
    assert lines[1].startswith("5 -127 ") and lines[1].endswith(" ")
    again = OccupancyGrid.load_map(tmp_path / "w.map")
    assert np.array_equal(again.cells, grid.cells)


@given(st.integers(1, 12), st.integers(1, 12), st.data())
def test_map_text_round_trip(w, h, data):
    cells = np.array(data.draw(st.lists(st.integers(-128, 127), min_size=w * h, max_size=w * h)),
                     dtype=np.int8).reshape(h, w)
    grid = OccupancyGrid(-1.25, 3.5, 0.05, cells)
    back = OccupancyGrid.from_map_text(grid.to_map_text())
    assert np.array_equal(back.cells, cells) and (back.origin_x, back.origin_y) == (-1.25, 3.5)


def test_world_cell_conversion_matches_the_lab():
    grid = OccupancyGrid.empty(200, 200, 0.05, -5.0, -5.0)
    assert grid.world_to_cell(0.0, 0.0) == (100, 100)
    assert grid.world_to_cell(-5.0, -4.999) == (0, 0)
    assert grid.world_to_cell(4.99, 4.99) == (199, 199)
    assert grid.cell_to_world(100, 100) == pytest.approx((0.025, 0.025))
    assert grid.in_grid(199, 0) and not grid.in_grid(200, 0) and not grid.in_grid(-1, 3)
    xs, ys = grid.world_to_cell(np.array([0.0, 1.0]), np.array([0.0, -1.0]))
    assert xs.tolist() == [100, 120] and ys.tolist() == [100, 80]


BAD = [
    ("0 0 2 2\n0 0 \n0 0 \n", ":1: bad header: expected 'origin_x origin_y width height meters_per_cell'"),
    ("0 0 two 2 0.05\n0 0 \n0 0 \n", ":1: bad header: not numbers"),
    ("0 0 2 2 -0.05\n0 0 \n0 0 \n", ":1: bad header: width, height and meters_per_cell must be positive"),
    ("0 0 3 2 0.05\n0 0 0 \n0 0 \n", ":3: short row: expected 3 values, found 2"),
    ("0 0 2 2 0.05\n0 0 \n0 x \n", ":3: not an integer: 'x'"),
    ("0 0 2 3 0.05\n0 0 \n0 0 \n", ":4: wrong size: expected 3 rows of cells, found 2"),
    ("0 0 2 1 0.05\n0 0 \n0 0 \n", ":3: wrong size: expected 1 rows of cells, found 2"),
    ("0 0 2 2 0.05\n0 0 \n0 200 \n", ":3: value out of int8 range [-128, 127]: 200"),
    ("0 0 2 2 0.05\n-129 0 \n0 0 \n", ":2: value out of int8 range [-128, 127]: -129"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_malformed_map_names_file_and_line(tmp_path, capsys, text, message):
    path = tmp_path / "bad.map"
    path.write_text(text)
    with pytest.raises(MapFileError) as err:
        OccupancyGrid.load_map(path)
    assert str(err.value).startswith(f"{path}{message}")
    assert main(["map", "show", str(path)]) == 2
    err_line = capsys.readouterr().err
    assert err_line.count("\n") == 1 and f"{path}{message}" in err_line


def test_convert_refuses_bad_input_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.map"
    bad.write_text("0 0 2 2 0.05\n0 0 \n")
    assert main(["map", "convert", str(bad), str(tmp_path / "out.png")]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.map"]


def test_ros_and_png_round_trips(data_dir, tmp_path):
    grid = OccupancyGrid.load_map(data_dir / "maps" / "obstacle_slam_10mx10m_5cm.map")
    assert main(["map", "convert", str(data_dir / "maps" / "obstacle_slam_10mx10m_5cm.map"),
                 str(tmp_path / "m.png")]) == 0
    png = load_grid(tmp_path / "m.png")
    assert np.array_equal(png.cells, grid.cells) and (png.origin_x, png.meters_per_cell) == (-5.0, 0.05)
    written = save_grid(grid, tmp_path / "m.yaml")
    assert [p.name for p in written] == ["m.yaml", "m.pgm"]
    ros = load_grid(tmp_path / "m.yaml")
    assert np.array_equal(ros.cells > 0, grid.cells > 0) and np.array_equal(ros.cells < 0, grid.cells < 0)
    assert (ros.origin_x, ros.origin_y, ros.meters_per_cell) == (-5.0, -5.0, 0.05)
    back = tmp_path / "back.map"
    assert main(["map", "convert", str(tmp_path / "m.png"), str(back)]) == 0
    assert back.read_bytes() == (data_dir / "maps" / "obstacle_slam_10mx10m_5cm.map").read_bytes()


def test_bad_ros_yaml(tmp_path):
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\n")
    with pytest.raises(MapFileError, match="missing key 'origin'"):
        load_grid(tmp_path / "m.yaml")
    (tmp_path / "m.yaml").write_text("image: [\n")
    with pytest.raises(MapFileError, match="not valid YAML"):
        load_grid(tmp_path / "m.yaml")
    with pytest.raises(MapFileError, match="unknown map format .txt"):
        load_grid(tmp_path / "m.txt")


def test_map_show_png_and_json(data_dir, tmp_path, capsys):
    assert main(["map", "show", str(data_dir / "maps" / "convex_10mx10m_5cm.map"), "--png",
                 str(tmp_path / "s.png"), "--json"]) == 0
    import json
    res = json.loads(capsys.readouterr().out)
    assert res["width"] == 200 and (tmp_path / "s.png").stat().st_size > 1000
