"""Frontiers: the borders between known free space and unknown space (Yamauchi, 1997).

A frontier cell is a free cell (log-odds < 0) with an unknown neighbour (log-odds exactly 0,
4-connected). Frontier cells are grouped into frontiers by 8-connected labelling
(``scipy.ndimage.label``); frontiers shorter than ``min_length`` metres (cell count times the
cell size) are dropped, as the lab's ``find_map_frontiers`` does with its 0.35 m minimum.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from botlab.maps.grid import OccupancyGrid

_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool)
_SQUARE = np.ones((3, 3), bool)


@dataclass(frozen=True)
class Frontier:
    """One frontier: its cells ((n, 2) int, x and y), centroid (x, y) in metres, length in metres."""

    cells: np.ndarray = field(repr=False)
    centroid: tuple[float, float]
    length: float


def frontier_mask(cells: np.ndarray) -> np.ndarray:
    """Boolean (h, w) mask of free cells 4-adjacent to an unknown cell (the map's border does not
    count as unknown)."""
    unknown = cells == 0
    beside_unknown = ndimage.binary_dilation(unknown, structure=_CROSS, border_value=0)
    return (cells < 0) & beside_unknown


def find_frontiers(grid: OccupancyGrid, min_length: float = 0.35) -> list[Frontier]:
    """The frontiers of ``grid`` at least ``min_length`` metres long, longest first."""
    mask = frontier_mask(grid.cells)
    labels, n = ndimage.label(mask, structure=_SQUARE)
    if n == 0:
        return []
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    keep = np.flatnonzero(sizes * grid.meters_per_cell >= min_length)
    keep = keep[keep > 0]
    if keep.size == 0:
        return []
    ys, xs = np.nonzero(np.isin(labels, keep))
    lab = labels[ys, xs]
    order = np.argsort(lab, kind="stable")
    xs, ys, lab = xs[order], ys[order], lab[order]
    bounds = np.searchsorted(lab, keep)
    ends = np.append(bounds[1:], len(lab))
    out = []
    for b, e in zip(bounds, ends):
        cells = np.column_stack((xs[b:e], ys[b:e]))
        wx, wy = grid.cell_to_world(cells[:, 0], cells[:, 1])
        out.append(Frontier(cells, (float(wx.mean()), float(wy.mean())), len(cells) * grid.meters_per_cell))
    out.sort(key=lambda f: -f.length)
    return out
