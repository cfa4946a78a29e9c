"""The sensor model (the lab's ``SensorModel::likelihood``): how well a scan fits the map from a pose.

Two models, chosen by ``[slam] sensor_model``:

``likelihood-field`` (Thrun, Probabilistic Robotics, table 6.3): the distance ``d`` from each
ray's end to the nearest occupied cell (a Euclidean distance transform of the map, SciPy,
capped at ``max_likelihood_distance``) gives the ray the probability::

    p = z_hit * N(d; 0, sigma_hit) + z_rand / max_range

and a pose the sum of ``log p`` over its rays. ``log p`` is tabulated once per map (float32),
so scoring a ray is a rigid transform of its body-frame end point and one table read. The table
is ``likelihood_upsample`` times finer than the map, filled by bilinear interpolation between
the cell centres: a nearest-cell field is flat across each 5 cm cell, which costs the
estimate centimetres and degrees; the finer table gives nearly bilinear accuracy for one read.
After mapping, the table is updated only around the cells whose occupancy changed
(:meth:`SensorModel.update_map`), so a scan costs the same in a map of any size.

``endpoint`` (the lab's simple scoring): a ray whose end cell is occupied scores that cell's
log-odds; otherwise it scores half the larger positive log-odds of the cells just before and
just after its end along the ray. The summed score is the pose's log-likelihood in units of a
saturated cell (score / 127). (Weights proportional to the score itself, as the lab's template
has them, barely tell poses apart: one 5 cm off keeps about half the weight of the true one,
and the estimate wanders along walls.)

Rays shorter than ``min_laser_distance`` or longer than ``max_laser_distance`` are not scored;
``ray_stride`` keeps every n-th ray.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt

from botlab.slam.moving_laser_scan import MovingLaserScan
from botlab.maps.grid import OccupancyGrid

LIKELIHOOD_FIELD = 0
ENDPOINT = 1
KINDS = {"likelihood-field": LIKELIHOOD_FIELD, "endpoint": ENDPOINT}

_NEIGHBOUR_FRACTION = np.float32(0.5)


class Field(NamedTuple):
    """What a scored ray reads: ``table`` (float32, ``height * width + 1`` entries, row-major,
    the last one for ray ends outside the map), the grid's geometry and the model ``kind`` that
    reads it (:data:`LIKELIHOOD_FIELD` or :data:`ENDPOINT`); the kernels take it as it is."""

    table: np.ndarray
    width: int
    height: int
    origin_x: float
    origin_y: float
    cells_per_meter: float
    kind: int


class Rays(NamedTuple):
    """The scored rays of one scan in the robot's frame at the scan's end, in cell units
    (float32): end points ``ex``, ``ey`` and unit directions ``dx``, ``dy`` times one cell."""

    ex: np.ndarray
    ey: np.ndarray
    dx: np.ndarray
    dy: np.ndarray

    @property
    def n_rays(self) -> int:
        """The number of rays (``len`` is the record's four arrays)."""
        return int(self.ex.size)


@njit(cache=True, fastmath=True, inline="always")
def pose_log_likelihood(gx, gy, c, s, rays, field):
    """Log-likelihood of the :class:`Rays` from a pose at cell coordinates (gx, gy) of the
    :class:`Field` with heading cos ``c``, sin ``s`` (float32)."""
    ex, ey, dx, dy = rays.ex, rays.ey, rays.dx, rays.dy
    table, width, height, kind = field.table, field.width, field.height, field.kind
    n = ex.size
    outside = width * height
    fw = np.float32(width)
    fh = np.float32(height)
    if kind == LIKELIHOOD_FIELD:
        total = np.float32(0.0)
        for k in range(n):
            px = gx + c * ex[k] - s * ey[k]
            py = gy + s * ex[k] + c * ey[k]
            inside = (px >= 0) & (px < fw) & (py >= 0) & (py < fh)
            idx = np.int64(py) * width + np.int64(px) if inside else outside
            total += table[idx]
        return total
    score = np.float32(0.0)
    for k in range(n):
        px = gx + c * ex[k] - s * ey[k]
        py = gy + s * ex[k] + c * ey[k]
        ux = c * dx[k] - s * dy[k]
        uy = s * dx[k] + c * dy[k]
        v = table[_cell(px, py, fw, fh, width, outside)]
        if v > 0:
            score += v
        else:
            before = table[_cell(px - ux, py - uy, fw, fh, width, outside)]
            after = table[_cell(px + ux, py + uy, fw, fh, width, outside)]
            score += _NEIGHBOUR_FRACTION * max(max(before, after), np.float32(0.0))
    return score / np.float32(127.0)


@njit(cache=True, inline="always")
def _cell(px, py, fw, fh, width, outside):
    if px >= 0 and px < fw and py >= 0 and py < fh:
        return np.int64(py) * width + np.int64(px)
    return outside


@njit(cache=True)
def _upsample(coarse, k, out, x0, y0, x1, y1):
    """Bilinear interpolation of ``coarse`` (values at cell centres) at the centres of a grid
    ``k`` times finer, over the fine cells of coarse cells [x0, x1) x [y0, y1); beyond the
    outer centres the edge values hold."""
    h, w = coarse.shape
    for fy in range(y0 * k, y1 * k):
        v = (fy + 0.5) / k - 0.5
        ya = min(max(int(np.floor(v)), 0), h - 1)
        yb = min(ya + 1, h - 1)
        ty = min(max(v - ya, 0.0), 1.0)
        for fx in range(x0 * k, x1 * k):
            u = (fx + 0.5) / k - 0.5
            xa = min(max(int(np.floor(u)), 0), w - 1)
            xb = min(xa + 1, w - 1)
            tx = min(max(u - xa, 0.0), 1.0)
            top = coarse[ya, xa] * (1 - tx) + coarse[ya, xb] * tx
            bottom = coarse[yb, xa] * (1 - tx) + coarse[yb, xb] * tx
            out[fy * w * k + fx] = top * (1 - ty) + bottom * ty


@njit(cache=True, fastmath=True)
def _score(x, y, theta, rays, field, out):
    ox, oy, cpm = field.origin_x, field.origin_y, field.cells_per_meter
    for i in range(x.size):
        gx = np.float32((x[i] - ox) * cpm)
        gy = np.float32((y[i] - oy) * cpm)
        c = np.float32(math.cos(theta[i]))
        s = np.float32(math.sin(theta[i]))
        out[i] = pose_log_likelihood(gx, gy, c, s, rays, field)



def _geometry(grid: OccupancyGrid) -> tuple:
    return (grid.width, grid.height, grid.origin_x, grid.origin_y, grid.meters_per_cell)


class SensorModel:
    """Scores poses against a map with the ``[slam]`` sensor-model parameters."""

    def __init__(self, kind: str = "likelihood-field", sigma_hit: float = 0.05, z_hit: float = 0.9,
                 z_rand: float = 0.1, ray_stride: int = 1, max_likelihood_distance: float = 0.5,
                 min_range: float = 0.15, max_range: float = 5.0, upsample: int = 1) -> None:
        if kind not in KINDS:
            raise ValueError(f"unknown sensor model {kind!r}")
        self.kind = kind
        self.kind_id = KINDS[kind]
        self.sigma_hit, self.z_hit, self.z_rand = float(sigma_hit), float(z_hit), float(z_rand)
        self.ray_stride = max(1, int(ray_stride))
        self.max_likelihood_distance = float(max_likelihood_distance)
        self.min_range, self.max_range = float(min_range), float(max_range)
        self.upsample = max(1, int(upsample))
        self.field: Field | None = None
        self.occupied_cells = 0  # in the map the table was built from
        self._occupied = np.zeros((0, 0), bool)  # the occupied cells of the map the table was built from
        self._geometry: tuple | None = None

    @classmethod
    def from_config(cls, slam) -> "SensorModel":
        return cls(slam.sensor_model, slam.sigma_hit, slam.z_hit, slam.z_rand, slam.ray_stride,
                   slam.max_likelihood_distance, slam.min_laser_distance, slam.max_laser_distance,
                   slam.likelihood_upsample)

    def ray_log_likelihood(self, distance) -> np.ndarray:
        """``log p`` of rays ending ``distance`` (m) from the nearest obstacle (likelihood field)."""
        d = np.minimum(np.asarray(distance, dtype=np.float64), self.max_likelihood_distance)
        gauss = np.exp(-0.5 * (d / self.sigma_hit) ** 2) / (math.sqrt(2 * math.pi) * self.sigma_hit)
        return np.log(self.z_hit * gauss + self.z_rand / self.max_range)

    def set_map(self, grid: OccupancyGrid) -> Field:
        """Build the table the rays read from the whole of ``grid``. The likelihood field
        depends only on which cells are occupied, so it is rebuilt only when that set changed."""
        occupied = grid.cells > 0
        if (self.kind_id == LIKELIHOOD_FIELD and self.field is not None
                and self._geometry == _geometry(grid) and np.array_equal(occupied, self._occupied)):
            return self.field
        self._occupied, self.occupied_cells = occupied, int(occupied.sum())
        field = self._allocate(grid)
        self._refresh(grid, 0, 0, grid.width, grid.height)
        return field

    def update_map(self, grid: OccupancyGrid, box: tuple[int, int, int, int],
                   shift: tuple[int, int] = (0, 0)) -> Field:
        """Bring the table up to date after mapping changed cells only inside ``box``
        (x0, y0, x1, y1: cells of ``grid``, ends excluded) and the grid grew by ``shift`` (the
        cells (dx, dy) the old ones moved by; :meth:`OccupancyGrid.grow_to_cover`) since the
        last update. The work is bounded by the box (and, after a growth, the old grid's
        border), never the whole map: the likelihood field is recomputed only within
        ``max_likelihood_distance`` of cells whose occupancy changed, from a distance
        transform of a window that holds every obstacle that near. Falls back to
        :meth:`set_map` when the table was never built."""
        if self.field is None:
            return self.set_map(grid)
        if shift != (0, 0) or self._geometry != _geometry(grid):
            self._grow(grid, shift)
        h, w = grid.cells.shape
        x0, y0 = max(int(box[0]), 0), max(int(box[1]), 0)
        x1, y1 = min(int(box[2]), w), min(int(box[3]), h)
        if x0 >= x1 or y0 >= y1:
            return self.field
        new = grid.cells[y0:y1, x0:x1] > 0
        old = self._occupied[y0:y1, x0:x1]
        if self.kind_id == ENDPOINT:
            self._coarse[y0:y1, x0:x1] = grid.cells[y0:y1, x0:x1]
        changed = new != old
        if not changed.any():
            return self.field
        self.occupied_cells += int(new.sum()) - int(old.sum())
        self._occupied[y0:y1, x0:x1] = new
        if self.kind_id == LIKELIHOOD_FIELD:
            rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
            pad = self._pad(grid)
            self._refresh(grid, x0 + cols[0] - pad, y0 + rows[0] - pad,
                          x0 + cols[-1] + 1 + pad, y0 + rows[-1] + 1 + pad)
        return self.field

    # ----- the table ------------------------------------------------------------------------

    def _pad(self, grid: OccupancyGrid) -> int:
        """Cells beyond which an obstacle no longer changes the likelihood field."""
        return int(math.ceil(self.max_likelihood_distance / grid.meters_per_cell)) + 1

    def _allocate(self, grid: OccupancyGrid) -> Field:
        """An empty table for ``grid`` (every entry ``far``), and its Field."""
        self._geometry = _geometry(grid)
        self._k = k = self.upsample if self.kind_id == LIKELIHOOD_FIELD else 1
        self._far = far = (float(self.ray_log_likelihood(self.max_likelihood_distance))
                           if self.kind_id == LIKELIHOOD_FIELD else 0.0)
        self._table = np.full(grid.cells.size * k * k + 1, far, dtype=np.float32)
        # the coarse field is the table itself unless a finer table is interpolated from it
        self._coarse = (self._table[:-1].reshape(grid.cells.shape) if k == 1
                        else np.full(grid.cells.shape, far, dtype=np.float32))
        self.field = Field(self._table, grid.width * k, grid.height * k, float(grid.origin_x),
                           float(grid.origin_y), float(grid.cells_per_meter) * k, self.kind_id)
        return self.field

    def _refresh(self, grid: OccupancyGrid, x0: int, y0: int, x1: int, y1: int) -> None:
        """Recompute the table over cells [x0, x1) x [y0, y1) (clipped to the grid) from
        ``self._occupied``."""
        h, w = grid.cells.shape
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x0 >= x1 or y0 >= y1:
            return
        if self.kind_id == ENDPOINT:
            self._coarse[y0:y1, x0:x1] = grid.cells[y0:y1, x0:x1]
            return
        pad = self._pad(grid)
        wx0, wy0, wx1, wy1 = max(x0 - pad, 0), max(y0 - pad, 0), min(x1 + pad, w), min(y1 + pad, h)
        window = self._occupied[wy0:wy1, wx0:wx1]
        if window.any():
            # every obstacle within ``pad`` of the box lies in the window: the window's
            # distance transform is exact wherever the field is not saturated
            dist = distance_transform_edt(~window)[y0 - wy0:y1 - wy0, x0 - wx0:x1 - wx0]
            self._coarse[y0:y1, x0:x1] = self.ray_log_likelihood(dist * grid.meters_per_cell)
        else:
            self._coarse[y0:y1, x0:x1] = self._far
        k = self._k
        if k > 1:  # fine cells read the coarse centres one cell around
            _upsample(self._coarse, k, self._table, max(x0 - 1, 0), max(y0 - 1, 0),
                      min(x1 + 1, w), min(y1 + 1, h))

    def _grow(self, grid: OccupancyGrid, shift: tuple[int, int]) -> None:
        """Lay the table onto ``grid``, which grew around the old one (its cells moved by
        ``shift``), and refresh the band along the old border: the new cells there may lie
        near the old obstacles."""
        dx, dy = int(shift[0]), int(shift[1])
        oh, ow = self._occupied.shape
        old_occupied, old_coarse = self._occupied, self._coarse
        old_fine = self._table[:-1].reshape(oh * self._k, ow * self._k)
        self._allocate(grid)
        k = self._k
        self._occupied = np.zeros(grid.cells.shape, bool)
        self._occupied[dy:dy + oh, dx:dx + ow] = old_occupied
        self._coarse[dy:dy + oh, dx:dx + ow] = old_coarse
        if k > 1:
            fine = self._table[:-1].reshape(grid.height * k, grid.width * k)
            fine[dy * k:(dy + oh) * k, dx * k:(dx + ow) * k] = old_fine
        pad = 2 * self._pad(grid)
        for bx0, by0, bx1, by1 in ((dx - pad, dy - pad, dx + ow + pad, dy + pad),
                                   (dx - pad, dy + oh - pad, dx + ow + pad, dy + oh + pad),
                                   (dx - pad, dy, dx + pad, dy + oh),
                                   (dx + ow - pad, dy, dx + ow + pad, dy + oh)):
            self._refresh(grid, bx0, by0, bx1, by1)

    def require_field(self) -> Field:
        """The table the rays read (after :meth:`set_map`)."""
        if self.field is None:
            raise RuntimeError("SensorModel.set_map must be called before scoring")
        return self.field

    def rays(self, body_scan: MovingLaserScan) -> Rays:
        """The rays to score, from a scan in the robot's frame at the scan's end."""
        cpm = self.require_field().cells_per_meter
        r = body_scan.ranges[::self.ray_stride]
        keep = (r >= self.min_range) & (r <= self.max_range)
        r = r[keep]
        th = body_scan.theta[::self.ray_stride][keep]
        ct, st = np.cos(th), np.sin(th)
        f32 = np.float32
        return Rays(((body_scan.x[::self.ray_stride][keep] + r * ct) * cpm).astype(f32),
                    ((body_scan.y[::self.ray_stride][keep] + r * st) * cpm).astype(f32),
                    ct.astype(f32), st.astype(f32))

    def log_likelihood(self, x, y, theta, rays: Rays) -> np.ndarray:
        """Log-likelihood (the end-point model: its score / 127) of each pose (arrays, m, rad)."""
        f = self.require_field()
        x = np.ascontiguousarray(x, np.float64)
        out = np.empty(x.size, dtype=np.float64)
        _score(x, np.ascontiguousarray(y, np.float64),
               np.ascontiguousarray(theta, np.float64), rays, f, out)
        return out

    def fit(self, log_mean_likelihood: float, num_rays: int) -> float:
        """A per-ray measure of how well the cloud fits (for augmented MCL's w_slow / w_fast):
        the geometric mean over rays of the cloud's mean likelihood."""
        if num_rays == 0:
            return 1.0
        return math.exp(log_mean_likelihood / num_rays)
