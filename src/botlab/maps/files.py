"""Map files in every format botlab reads and writes, chosen by extension.

- ``.map``: the lab's text format (:mod:`botlab.maps.grid`), byte-compatible.
- ``.yaml`` + ``.pgm``: ROS map_server (trinary): occupied -> 0, free -> 254, unknown -> 205;
  read back with the YAML's ``occupied_thresh`` / ``free_thresh`` / ``negate`` (modes trinary
  and scale), occupied as +127 and free as -127.
- ``.png``: lossless 8-bit grey, ``grey = 127 - log_odds`` (so -128..127 -> 255..0; unknown 127),
  with origin and resolution in PNG text chunks. A PNG without them is read with resolution
  0.05 m centred on (0, 0).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, PngImagePlugin, UnidentifiedImageError

from botlab.fileio import atomic_open, atomic_path, read_yaml
from botlab.maps.grid import MapFileError, OccupancyGrid

ROS_OCCUPIED, ROS_FREE, ROS_UNKNOWN = 0, 254, 205


def load_grid(path: str | Path) -> OccupancyGrid:
    """Read a grid from a `.map`, ROS `.yaml` (+ image) or `.png` / `.pgm` file."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".map":
        return OccupancyGrid.load_map(path)
    if ext in (".yaml", ".yml"):
        return _load_ros(path)
    if ext in (".png", ".pgm"):
        return _load_image(path)
    raise MapFileError(f"{path}: unknown map format {ext or '(no extension)'}: use .map, .yaml, .png or .pgm")


def save_grid(grid: OccupancyGrid, path: str | Path) -> list[Path]:
    """Write ``grid`` to ``path`` in the format its extension names; return the files written."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".map":
        grid.save_map(path)
        return [path]
    if ext in (".yaml", ".yml"):
        return _save_ros(grid, path)
    if ext == ".png":
        _save_png(grid, path)
        return [path]
    if ext == ".pgm":
        _save_pgm(grid, path)
        return [path]
    raise MapFileError(f"{path}: unknown map format {ext or '(no extension)'}: use .map, .yaml, .png or .pgm")


# A map_server YAML is a few lines; anything bigger is not one.
MAX_YAML_BYTES = 65536


def _finite(path: Path, key: str, value, positive: bool = False) -> float:
    """``value`` as a finite float (positive with ``positive``), else :class:`MapFileError`."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        v = math.nan
    if not math.isfinite(v) or (positive and not v > 0):
        raise MapFileError(f"{path}: {key} must be a finite{' positive' if positive else ''} number, got {str(value)[:40]}")
    return v


def _open_image(path: Path) -> np.ndarray:
    if path.exists() and not path.is_file():
        raise MapFileError(f"{path}: not a regular file")
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("L"), dtype=np.uint8)
    except FileNotFoundError:
        raise MapFileError(f"{path}: no such file") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        # Pillow reports a malformed header or short pixel data as ValueError or SyntaxError
        raise MapFileError(f"{path}: not a readable image ({exc})") from None


def _load_image(path: Path) -> OccupancyGrid:
    grey = _open_image(path)
    meta: dict[str, str] = {}
    if path.suffix.lower() == ".png":
        with Image.open(path) as im:
            meta = dict(getattr(im, "text", {}) or {})
    h, w = grey.shape
    mpc = _finite(path, "PNG text botlab:meters_per_cell", meta.get("botlab:meters_per_cell", 0.05), True)
    ox = _finite(path, "PNG text botlab:origin_x", meta.get("botlab:origin_x", -w * mpc / 2))
    oy = _finite(path, "PNG text botlab:origin_y", meta.get("botlab:origin_y", -h * mpc / 2))
    if path.suffix.lower() == ".pgm":
        cells = _trinary(grey, 0.65, 0.196, False)
    else:
        cells = (127 - grey.astype(np.int16)).astype(np.int8)
    # Image row 0 is the top (largest y); grid row 0 is y = 0.
    return OccupancyGrid(ox, oy, mpc, np.flipud(cells))


def _trinary(grey: np.ndarray, occ: float, free: float, negate: bool) -> np.ndarray:
    p = grey / 255.0 if negate else (255 - grey.astype(float)) / 255.0
    cells = np.zeros(grey.shape, np.int8)
    cells[p > occ] = 127
    cells[p < free] = -127
    return cells


def _load_ros(path: Path) -> OccupancyGrid:
    try:
        meta = read_yaml(path, MAX_YAML_BYTES)
    except FileNotFoundError:
        raise MapFileError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise MapFileError(f"{path}:1: not UTF-8 text (is this a map_server YAML file?)") from None
    except ValueError as exc:  # too large, not a regular file
        raise MapFileError(str(exc)) from None
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        where = f":{line + 1}" if line is not None else ""
        why = " (aliases are not allowed)" if "aliases" in str(exc) else ""
        raise MapFileError(f"{path}{where}: not valid YAML{why}") from None
    if not isinstance(meta, dict):
        raise MapFileError(f"{path}:1: expected a map_server YAML mapping")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapFileError(f"{path}: missing key '{key}'")
    origin = meta["origin"]
    if not (isinstance(origin, list) and len(origin) >= 2 and all(isinstance(v, (int, float)) for v in origin)):
        raise MapFileError(f"{path}: key 'origin' must be [x, y, yaw]")
    ox, oy = (_finite(path, "key 'origin'", v) for v in origin[:2])
    yaw = _finite(path, "key 'origin' yaw", origin[2]) if len(origin) > 2 else 0.0
    if abs(yaw) > 1e-9:
        raise MapFileError(f"{path}: key 'origin': a rotated map (yaw {yaw:g}) is not supported")
    try:
        mpc = float(meta["resolution"])
        occ = float(meta.get("occupied_thresh", 0.65))
        free = float(meta.get("free_thresh", 0.196))
    except (TypeError, ValueError, OverflowError):
        raise MapFileError(f"{path}: resolution and thresholds must be numbers") from None
    if not mpc > 0:
        raise MapFileError(f"{path}: key 'resolution' must be positive")
    if not math.isfinite(mpc):
        raise MapFileError(f"{path}: key 'resolution' must be finite")
    if not isinstance(meta["image"], str):
        raise MapFileError(f"{path}: key 'image' must be a file name")
    negate = bool(meta.get("negate", 0))
    mode = meta.get("mode", "trinary")
    grey = _open_image(path.parent / str(meta["image"]))
    if mode == "scale":
        p = grey / 255.0 if negate else (255 - grey.astype(float)) / 255.0
        cells = np.where(p > occ, 127, np.where(p < free, -127, 0)).astype(np.int8)
        mid = (p >= free) & (p <= occ)
        logit = np.log(np.clip(p, 1e-3, 1 - 1e-3) / np.clip(1 - p, 1e-3, 1))
        cells[mid] = np.clip(np.round(logit[mid] * 20), -126, 126).astype(np.int8)
    elif mode == "trinary":
        cells = _trinary(grey, occ, free, negate)
    else:
        raise MapFileError(f"{path}: key 'mode': {mode!r} is not supported (trinary, scale)")
    return OccupancyGrid(ox, oy, mpc, np.flipud(cells))


def _ros_grey(grid: OccupancyGrid) -> np.ndarray:
    grey = np.full(grid.cells.shape, ROS_UNKNOWN, np.uint8)
    grey[grid.cells > 0] = ROS_OCCUPIED
    grey[grid.cells < 0] = ROS_FREE
    return np.flipud(grey)


def _save_pgm(grid: OccupancyGrid, path: Path) -> None:
    with atomic_path(path) as tmp:
        Image.fromarray(_ros_grey(grid), "L").save(tmp, format="PPM")


def _save_ros(grid: OccupancyGrid, path: Path) -> list[Path]:
    pgm = path.with_suffix(".pgm")
    _save_pgm(grid, pgm)
    text = (f"image: {pgm.name}\nresolution: {grid.meters_per_cell:g}\n"
            f"origin: [{grid.origin_x:g}, {grid.origin_y:g}, 0.0]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n")
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return [path, pgm]


def _save_png(grid: OccupancyGrid, path: Path) -> None:
    grey = (127 - grid.cells.astype(np.int16)).astype(np.uint8)
    info = PngImagePlugin.PngInfo()
    info.add_text("botlab:origin_x", repr(float(grid.origin_x)))
    info.add_text("botlab:origin_y", repr(float(grid.origin_y)))
    info.add_text("botlab:meters_per_cell", repr(float(grid.meters_per_cell)))
    with atomic_path(path) as tmp:
        Image.fromarray(np.flipud(grey), "L").save(tmp, format="PNG", pnginfo=info)
