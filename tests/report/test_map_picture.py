"""The map picture: cropped to what is known, classes by confidence, a round scale bar."""

from __future__ import annotations

import numpy as np
from hypothesis import given, strategies as st
from matplotlib.figure import Figure
from PIL import Image

from botlab.maps.picture import CONFIDENT_FREE, cell_classes, draw_map, map_picture, _scale_length
from botlab.maps import OccupancyGrid


def _grid() -> OccupancyGrid:
    g = OccupancyGrid.empty(200, 200, 0.05)          # 10 m x 10 m centred on (0, 0)
    g.cells[100:120, 100:140] = -127                 # 2 m x 1 m known free from (0, 0)
    g.cells[100:120, 139] = 100                      # a wall on its east side
    g.cells[100, 100] = -3                           # one barely free cell
    return g


def test_classes_follow_the_confidence_threshold():
    cells = np.array([[0, 5, -1, -CONFIDENT_FREE + 1, -CONFIDENT_FREE, -127]], np.int8)
    assert cell_classes(cells).tolist() == [[0, 1, 2, 2, 3, 3]]


def test_the_picture_is_cropped_to_the_known_cells_and_path_with_a_margin():
    fig = Figure()
    ax = fig.add_subplot()
    draw_map(ax, _grid(), paths={"TRUE_POSE": np.array([[0.5, 0.5], [-1.0, 0.5]])}, start=(0.0, 0.0, 0.0))
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert np.allclose([x0, x1, y0, y1], [-1.3, 2.3, -0.3, 1.3])
    assert {t.get_text() for t in ax.get_legend().get_texts()} >= {"true pose (TRUE_POSE)", "start", "occupied"}


def test_map_picture_writes_a_titled_png(tmp_path):
    out = map_picture(_grid(), tmp_path / "m.png", "m.map", start=(0.0, 0.0))
    with Image.open(out) as im:
        assert im.format == "PNG" and 300 < im.width < 1200 and 200 < im.height < 1200


def test_an_empty_grid_shows_the_whole_grid(tmp_path):
    fig = Figure()
    ax = fig.add_subplot()
    draw_map(ax, OccupancyGrid.empty(20, 10, 0.1), legend=False)
    assert np.allclose(ax.get_xlim(), [-1.3, 1.3])


@given(st.floats(0.01, 1000.0))
def test_scale_bar_is_a_round_length_near_a_fifth(span):
    length = _scale_length(span)
    mantissa = length / 10 ** np.floor(np.log10(length) + 1e-9)
    assert round(mantissa, 6) in (1.0, 2.0, 5.0)
    assert span / 5 / 2.5 - 1e-9 <= length <= span / 5 + 1e-9
