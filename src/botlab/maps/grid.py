"""The occupancy grid (int8 log-odds), the one world <-> cell rule, and the lab's `.map` format.

Cell (x, y) covers [origin + x*mpc, origin + (x+1)*mpc) in both axes; cells are stored
row-major, index ``y*width + x`` (``cells[y, x]`` here). Occupied means log-odds > 0, unknown 0,
free < 0. World -> cell is ``floor((x - origin) * (1 / mpc))``: the lab's
``global_position_to_grid_cell`` arithmetic (offset times cells per metre, float32 on float32
poses), floored so that a point left of the origin falls outside the grid (the lab's
``static_cast<int>`` truncates, which agrees inside the grid and puts such a point in cell 0).
Every grid in botlab (sim worlds, SLAM maps, obstacle distance grids, the planner) converts
with :func:`world_to_cell` / :func:`cell_coordinate` and :func:`cell_to_world`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import math

import numpy as np
from numba import vectorize

from botlab.errors import BotlabError
from botlab.fileio import atomic_open


# float32 first: a ufunc takes the first loop its inputs cast to safely
@vectorize(["int64(float32, float32, float32)", "int64(float64, float64, float64)"], cache=True)
def cell_coordinate(value, origin, meters_per_cell):
    """The cell index along one axis of the world coordinate ``value`` (m): ``floor((value -
    origin) * (1 / meters_per_cell))``, in float32 arithmetic for float32 arguments. A ufunc:
    scalars or arrays from Python, scalars inside Numba kernels."""
    cells_per_meter = np.float32(1.0) / meters_per_cell
    return math.floor((value - origin) * cells_per_meter)


def world_to_cell(x, y, origin_x, origin_y, meters_per_cell):
    """World metres -> integer cell (x, y) of a grid with that origin and cell size: ints for
    scalars, int64 arrays for arrays. Pass NumPy float32 values for the lab's float32 result."""
    cx = cell_coordinate(x, origin_x, meters_per_cell)
    cy = cell_coordinate(y, origin_y, meters_per_cell)
    if np.ndim(cx) == 0:
        return int(cx), int(cy)
    return cx, cy


def cell_to_world(cx, cy, origin_x, origin_y, meters_per_cell):
    """Cell (x, y) -> world metres of the cell's centre: floats for scalars, arrays for arrays."""
    x = (np.asarray(cx, dtype=float) + 0.5) * meters_per_cell + origin_x
    y = (np.asarray(cy, dtype=float) + 0.5) * meters_per_cell + origin_y
    if x.ndim == 0:
        return float(x), float(y)
    return x, y


# Log-odds a free cell needs to count as explored (confidently free): with the default miss odds
# of 1, ten more rays passed through it than ended in it. Coverage counts such cells, and the map
# pictures draw them white.
EXPLORED_LOG_ODDS = 10

# A growing grid extends itself by this many cells at a time (5 m at 5 cm): copying the grid
# is rare, and a scan that reaches the edge gets room for several more metres of driving.
GROW_BLOCK_CELLS = 100
# A grid grows to at most this many cells (as many as one occupancy_grid_t may carry: 100 MB).
MAX_GROWN_CELLS = 100_000_000


class MapFileError(BotlabError):
    """A map file is malformed; the message names the file and the line."""


@dataclass
class OccupancyGrid:
    """Log-odds grid: ``cells`` is an int8 array of shape (height, width)."""

    origin_x: float
    origin_y: float
    meters_per_cell: float
    cells: np.ndarray = field(repr=False)
    # The text this grid was parsed from, with a key of what it held: written back unchanged
    # while the grid still holds the same, so that odd spacing in a file survives a round trip.
    _source: tuple[tuple, str] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.cells = np.ascontiguousarray(self.cells, dtype=np.int8)
        if self.cells.ndim != 2:
            raise ValueError("cells must be a 2-D array (height, width)")
        if not self.meters_per_cell > 0:
            raise ValueError("meters_per_cell must be positive")

    @classmethod
    def empty(cls, width: int, height: int, meters_per_cell: float = 0.05,
              origin_x: float | None = None, origin_y: float | None = None) -> "OccupancyGrid":
        """An all-unknown grid; the origin defaults to centring the grid on (0, 0)."""
        ox = -width * meters_per_cell / 2 if origin_x is None else origin_x
        oy = -height * meters_per_cell / 2 if origin_y is None else origin_y
        return cls(ox, oy, meters_per_cell, np.zeros((height, width), np.int8))

    @classmethod
    def from_message(cls, m) -> "OccupancyGrid":
        """The grid an ``occupancy_grid_t`` carries (row-major cells, index y*width + x);
        ValueError when its sizes disagree."""
        cells = np.asarray(m.cells, dtype=np.int8)
        if m.width <= 0 or m.height <= 0 or cells.size != m.width * m.height or not m.meters_per_cell > 0:
            raise ValueError(f"occupancy_grid_t of {m.width} x {m.height} cells of {m.meters_per_cell} m "
                             f"carries {cells.size} cells")
        return cls(m.origin_x, m.origin_y, m.meters_per_cell, cells.reshape(m.height, m.width))

    @property
    def width(self) -> int:
        return self.cells.shape[1]

    @property
    def height(self) -> int:
        return self.cells.shape[0]

    @property
    def cells_per_meter(self) -> float:
        return 1.0 / self.meters_per_cell

    def copy(self) -> "OccupancyGrid":
        """A copy that shares nothing with this grid."""
        return OccupancyGrid(self.origin_x, self.origin_y, self.meters_per_cell, self.cells.copy())

    def world_to_cell(self, x, y):
        """World metres -> integer cell (x, y) (:func:`world_to_cell`)."""
        return world_to_cell(np.asarray(x, dtype=float), np.asarray(y, dtype=float),
                             float(self.origin_x), float(self.origin_y), float(self.meters_per_cell))

    def cell_to_world(self, cx, cy):
        """Cell (x, y) -> world metres of the cell's centre."""
        return cell_to_world(cx, cy, self.origin_x, self.origin_y, self.meters_per_cell)

    def in_grid(self, cx, cy):
        """Whether cell (x, y) lies inside the grid."""
        cx, cy = np.asarray(cx), np.asarray(cy)
        inside = (cx >= 0) & (cx < self.width) & (cy >= 0) & (cy < self.height)
        return bool(inside) if inside.ndim == 0 else inside

    def grow_to_cover(self, x_min: float, y_min: float, x_max: float, y_max: float,
                      block: int = GROW_BLOCK_CELLS, max_cells: int = MAX_GROWN_CELLS) -> tuple[int, int] | None:
        """Extend the grid (in place, in whole blocks of ``block`` cells on each side that
        needs it) until it covers the world box [x_min, x_max] x [y_min, y_max] (m). Every
        cell keeps its value and its place in the world: the origin moves by whole cells.
        Returns the shift (dx, dy) in cells of the old cells inside the new array (cells added
        below and left), or None when the box was covered already or covering it would take
        more than ``max_cells`` cells (a pose kilometres off: the grid stays as it is)."""
        lo_x, lo_y = self.world_to_cell(x_min, y_min)
        hi_x, hi_y = self.world_to_cell(x_max, y_max)
        if lo_x >= 0 and lo_y >= 0 and hi_x < self.width and hi_y < self.height:
            return None
        blocks = lambda short: -(-short // block) * block if short > 0 else 0  # noqa: E731
        left, below = blocks(-lo_x), blocks(-lo_y)
        right, above = blocks(hi_x - self.width + 1), blocks(hi_y - self.height + 1)
        if (self.height + below + above) * (self.width + left + right) > max_cells:
            return None
        cells = np.zeros((self.height + below + above, self.width + left + right), np.int8)
        cells[below:below + self.height, left:left + self.width] = self.cells
        self.cells = cells
        self.origin_x -= left * self.meters_per_cell
        self.origin_y -= below * self.meters_per_cell
        return left, below

    def cell_window(self, x_min: float, y_min: float, x_max: float, y_max: float,
                    pad: int = 0) -> tuple[int, int, int, int]:
        """The cells (x0, y0, x1, y1; ends excluded) holding the world box [x_min, x_max] x
        [y_min, y_max] (m), ``pad`` cells more on each side, clipped to the grid (empty when
        the box lies outside it)."""
        lo_x, lo_y = self.world_to_cell(x_min, y_min)
        hi_x, hi_y = self.world_to_cell(x_max, y_max)
        return (max(int(lo_x) - pad, 0), max(int(lo_y) - pad, 0),
                min(int(hi_x) + 1 + pad, self.width), min(int(hi_y) + 1 + pad, self.height))

    def occupied(self) -> np.ndarray:
        return self.cells > 0

    def free(self) -> np.ndarray:
        return self.cells < 0

    def unknown(self) -> np.ndarray:
        return self.cells == 0

    # ----- the lab's .map format -----------------------------------------------------------

    def to_map_text(self) -> str:
        """The lab's `.map` text: header, then one line per row (y = 0 first), each value
        followed by a space, as ``OccupancyGrid::saveToFile`` writes it."""
        if self._source is not None and self._source[0] == self._content_key():
            return self._source[1]
        header = f"{self.origin_x:g} {self.origin_y:g} {self.width} {self.height} {self.meters_per_cell:g}\n"
        lut = np.array([f"{v} " for v in range(-128, 128)], dtype=object)
        rows = ["".join(lut[row.astype(np.int16) + 128]) + "\n" for row in self.cells]
        return header + "".join(rows)

    def _content_key(self) -> tuple:
        return (self.origin_x, self.origin_y, self.meters_per_cell, self.cells.shape,
                hash(self.cells.tobytes()))

    def save_map(self, path: str | Path) -> None:
        """Write the lab's `.map` file atomically."""
        with atomic_open(path, "w") as fh:
            fh.write(self.to_map_text())

    @classmethod
    def from_map_text(cls, text: str, name: str = "<map>") -> "OccupancyGrid":
        """Parse the lab's `.map` text; errors name ``name`` and the line."""
        lines = text.split("\n")
        header = lines[0].split()
        if len(header) != 5:
            raise MapFileError(f"{name}:1: bad header: expected 'origin_x origin_y width height "
                               f"meters_per_cell', got {lines[0][:60]!r}")
        try:
            ox, oy = float(header[0]), float(header[1])
            width, height = int(header[2]), int(header[3])
            mpc = float(header[4])
        except ValueError:
            raise MapFileError(f"{name}:1: bad header: not numbers: {lines[0][:60]!r}") from None
        if width <= 0 or height <= 0 or not (mpc > 0) or not np.isfinite([ox, oy, mpc]).all():
            raise MapFileError(f"{name}:1: bad header: width, height and meters_per_cell must be "
                               f"positive and the origin finite, got {lines[0][:60]!r}")
        body = [ln for ln in lines[1:]]
        while body and not body[-1].strip():
            body.pop()
        if len(body) != height:
            raise MapFileError(f"{name}:{len(body) + 2 if len(body) < height else height + 2}: "
                               f"wrong size: expected {height} rows of cells, found {len(body)}")
        rows = []  # parsed row by row, so a header claiming a huge map allocates nothing
        for y, line in enumerate(body):
            tokens = line.split()
            if len(tokens) != width:
                raise MapFileError(f"{name}:{y + 2}: {'short' if len(tokens) < width else 'long'} "
                                   f"row: expected {width} values, found {len(tokens)}")
            try:
                row = np.array(tokens, dtype=np.int64)
            except ValueError:
                bad = next((t for t in tokens if not t.lstrip("+-").isdigit()), tokens[0])
                raise MapFileError(f"{name}:{y + 2}: not an integer: {bad[:20]!r}") from None
            except OverflowError:  # beyond int64
                raise MapFileError(f"{name}:{y + 2}: value out of int8 range [-128, 127]") from None
            lo, hi = row.min(), row.max()
            if lo < -128 or hi > 127:
                raise MapFileError(f"{name}:{y + 2}: value out of int8 range [-128, 127]: "
                                   f"{lo if lo < -128 else hi}")
            rows.append(row.astype(np.int8))
        grid = cls(ox, oy, mpc, np.stack(rows))
        grid._source = (grid._content_key(), text)
        return grid

    @classmethod
    def load_map(cls, path: str | Path) -> "OccupancyGrid":
        """Read a lab `.map` file."""
        try:
            text = Path(path).read_text()
        except FileNotFoundError:
            raise MapFileError(f"{path}: no such file") from None
        except UnicodeDecodeError:
            raise MapFileError(f"{path}:1: not a text .map file") from None
        return cls.from_map_text(text, str(path))
