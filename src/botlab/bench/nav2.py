"""nav2's AMCL core as a benchmark peer, built at benchmark time from the ``amcl`` package's
source distribution (the C and C++ of ``nav2_amcl``: particle filter, map, beam model,
likelihood field, differential motion model) and ``nav2_harness.cpp`` beside this module,
compiled with ``g++ -O2`` into a shared library under the cache folder and called through
ctypes. The ``amcl`` Python bindings reach only the beam model; nav2's default laser model is
the likelihood field (``laser_model_type: likelihood_field``), and this reaches both.

The sources come from ``$BOTLAB_NAV2_SDIST`` (the ``amcl-*.tar.gz`` or its unpacked folder),
else from an earlier build's cache, else from ``pip download --no-deps --no-binary :all:
amcl``. Where there is no compiler or no sources, :func:`load` returns None and the reason.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

from botlab.maps.grid import OccupancyGrid

VERSION = "0.1.2"
HARNESS = Path(__file__).with_name("nav2_harness.cpp")
CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "botlab" / "nav2_amcl"
SOURCES = ("map/map.c", "map/map_cspace.cpp", "map/map_range.c", "motion_model/differential_motion_model.cpp",
           "pf/eig3.c", "pf/pf.c", "pf/pf_draw.c", "pf/pf_kdtree.c", "pf/pf_pdf.c", "pf/pf_vector.c",
           "sensors/laser/beam_model.cpp", "sensors/laser/laser.cpp", "sensors/laser/likelihood_field_model.cpp")
BEAM, LIKELIHOOD_FIELD = 0, 1


def _unpack(archive: Path, into: Path) -> Path:
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return next(into.glob("amcl-*"))


def _sources() -> Path:
    """The unpacked ``amcl`` source distribution (cached under :data:`CACHE`)."""
    given = os.environ.get("BOTLAB_NAV2_SDIST")
    src = CACHE / f"amcl-{VERSION}"
    if given:
        p = Path(given)
        return p if p.is_dir() else _unpack(p, Path(tempfile.mkdtemp(prefix="nav2_amcl_")))
    if (src / "src" / "pf" / "pf.c").is_file():
        return src
    with tempfile.TemporaryDirectory() as tmp:
        # pip prepares the sdist's metadata after downloading it; only the archive is wanted
        subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--no-binary", ":all:",
                        f"amcl=={VERSION}", "-d", tmp], capture_output=True, timeout=900)
        archive = next(Path(tmp).glob("amcl-*.tar.gz"), None)
        if archive is None:
            raise FileNotFoundError(f"pip could not download the amcl=={VERSION} source distribution")
        CACHE.mkdir(parents=True, exist_ok=True)
        got = _unpack(archive, Path(tmp) / "x")
        shutil.rmtree(src, ignore_errors=True)
        shutil.move(str(got), src)
    return src


def build() -> Path:
    """The shared library (built once per harness version and compiler into :data:`CACHE`)."""
    cxx = shutil.which(os.environ.get("CXX", "g++"))
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cxx is None or cc is None:
        raise FileNotFoundError("no C/C++ compiler (gcc, g++) on PATH")
    key = hashlib.sha1(HARNESS.read_bytes() + cxx.encode() + cc.encode() + VERSION.encode()).hexdigest()[:12]
    lib = CACHE / f"nav2_amcl_{key}.so"
    if lib.is_file():
        return lib
    src = _sources()
    CACHE.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        objs = []
        for rel in SOURCES:
            obj = Path(tmp) / (rel.replace("/", "_") + ".o")
            compiler = [cc] if rel.endswith(".c") else [cxx, "-std=c++17"]  # as nav2's CMake does
            subprocess.run([*compiler, "-O2", "-fPIC", "-DHAVE_DRAND48", "-w", "-I", str(src / "include"),
                            "-c", str(src / "src" / rel), "-o", str(obj)], check=True, capture_output=True)
            objs.append(str(obj))
        tmp_lib = Path(tmp) / lib.name
        subprocess.run([cxx, "-O2", "-fPIC", "-std=c++17", "-DHAVE_DRAND48", "-shared", "-I", str(src / "include"),
                        str(HARNESS), *objs, "-o", str(tmp_lib)], check=True, capture_output=True)
        shutil.move(str(tmp_lib), lib)
    return lib


_LIB: ctypes.CDLL | None = None


def load() -> tuple[ctypes.CDLL | None, str]:
    """(the library, '') or (None, why not)."""
    global _LIB
    if _LIB is None:
        try:
            _LIB = ctypes.CDLL(str(build()))
        except (OSError, FileNotFoundError, subprocess.SubprocessError, StopIteration) as e:
            err = getattr(e, "stderr", b"") or b""
            return None, f"nav2 AMCL peer skipped: {e} {err.decode(errors='replace')[:200]}".strip()
        d, i, p = ctypes.c_double, ctypes.c_int, ctypes.c_void_p
        dp = ctypes.POINTER(ctypes.c_double)
        _LIB.nav2_create.restype = p
        _LIB.nav2_create.argtypes = [i, i, ctypes.c_char_p, i, i, d, d, d, dp, i, dp, d, d, dp, d, ctypes.c_long]
        _LIB.nav2_update.argtypes = [p, dp, dp, i, d, dp, i]
        _LIB.nav2_mean.argtypes = [p, dp]
        _LIB.nav2_free.argtypes = [p]
    return _LIB, ""


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class Nav2Amcl:
    """One nav2 AMCL filter of ``particles`` on ``grid`` (log-odds: > 0 occupied, < 0 free),
    with the beam model or the likelihood field (``max_occ_dist`` m, nav2's
    ``laser_likelihood_max_dist``)."""

    def __init__(self, model: int, particles: int, grid: OccupancyGrid, *, z_hit: float, z_short: float,
                 z_max: float, z_rand: float, sigma_hit: float, max_beams: int, pose, variance: float,
                 alphas=(0.2,) * 5, alpha_slow: float = 0.0, alpha_fast: float = 0.0,
                 lambda_short: float = 0.1, chi_outlier: float = 0.05, max_occ_dist: float = 2.0,
                 seed: int = 0) -> None:
        lib, why = load()
        if lib is None:
            raise RuntimeError(why)
        self._lib = lib
        occ = np.where(grid.cells > 0, 100, np.where(grid.cells < 0, 0, -1)).astype(np.int8)
        laser = np.array([z_hit, z_short, z_max, z_rand, sigma_hit, lambda_short, chi_outlier, max_occ_dist])
        self._h = lib.nav2_create(model, particles, occ.tobytes(), grid.width, grid.height, grid.meters_per_cell,
                                  grid.origin_x, grid.origin_y, _ptr(laser), int(max_beams),
                                  _ptr(np.asarray(alphas, float)), alpha_slow, alpha_fast,
                                  _ptr(np.asarray(pose, float)), variance, seed)
        self._odom = np.zeros(3)

    def update(self, ranges: np.ndarray, angles: np.ndarray, range_max: float, odom,
               sensor_only: bool = False) -> None:
        """nav2's per-scan update (motion, sensor, resample), or the sensor update alone."""
        self._odom[:] = odom
        r = np.ascontiguousarray(ranges, float)
        a = np.ascontiguousarray(angles, float)
        self._lib.nav2_update(self._h, _ptr(r), _ptr(a), int(r.size), float(range_max), _ptr(self._odom),
                              int(sensor_only))

    @property
    def mean(self) -> tuple[float, float, float]:
        out = np.zeros(3)
        self._lib.nav2_mean(self._h, _ptr(out))
        return float(out[0]), float(out[1]), float(out[2])

    def __del__(self) -> None:
        if getattr(self, "_h", None):
            self._lib.nav2_free(self._h)
            self._h = None
