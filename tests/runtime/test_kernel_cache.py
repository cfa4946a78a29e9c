"""The kernel cache's keys (each kernel module's own import closure) and the compile notice."""

from __future__ import annotations

import numba

from botlab.cli.common import compile_notice
from botlab.runtime import kernel_cache
from botlab.runtime.kernel_cache import ROOT, CompileWatch, dependencies, source_stamp


def _names(module: str) -> set[str]:
    return {str(p.relative_to(ROOT)) for p in dependencies(ROOT / module)}


def test_a_kernel_module_depends_on_the_kernels_it_compiles_in_and_not_on_its_package():
    pf = _names("slam/particle_filter.py")
    assert {"slam/particle_filter.py", "slam/action_model.py", "slam/sensor_model.py"} <= pf
    assert "slam/slam_node.py" not in pf and "slam/slam.py" not in pf
    sim = _names("sim/sim.py")
    assert {"sim/lidar.py", "sim/motors.py", "sim/robot.py", "sim/world.py"} <= sim
    assert "sim/node.py" not in sim
    assert "planning/obstacle_distance_grid.py" in _names("planning/astar.py")


def test_stamps_differ_per_module_and_are_stable():
    a, b = source_stamp(ROOT / "slam/mapping.py"), source_stamp(ROOT / "slam/particle_filter.py")
    assert a != b and a == source_stamp(ROOT / "slam/mapping.py")


def test_relative_imports_resolve(tmp_path, monkeypatch):
    pkg = tmp_path / "botlab" / "pkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\nfrom .c import f\nif True:\n    import botlab.pkg.d\n"
                              "def g():\n    from botlab.pkg import e\n")
    for name in "bcde":
        (pkg / f"{name}.py").write_text("")
    monkeypatch.setattr(kernel_cache, "ROOT", tmp_path / "botlab")
    got = {p.name for p in kernel_cache.imported_modules.__wrapped__(pkg / "a.py")}
    assert got == {"__init__.py", "b.py", "c.py", "d.py"}   # e is imported inside a function


def _kernel():
    def add_one(x):
        return x + 1
    add_one.__module__ = "botlab.fake_kernels"
    return numba.njit(add_one)


def test_the_notice_names_the_module_while_compiling_and_says_nothing_when_cached(capsys):
    k = _kernel()
    with compile_notice():
        assert k(1) == 2
    err = capsys.readouterr().err
    assert "compiling kernels (first run only): fake_kernels" in err
    assert "compiled 1 kernel of 1 module" in err
    with compile_notice():
        assert k(2) == 3                       # already compiled for int: nothing to say
    assert capsys.readouterr().err == ""


def test_the_watch_counts_only_botlab_kernels():
    other = numba.njit(lambda x: x * 2)
    seen: list[str] = []
    with CompileWatch(lambda m, q: seen.append(m)) as w:
        other(3)
        _kernel()(3)
    assert seen == ["botlab.fake_kernels"] and w.kernels == 1 and w.seconds > 0


def test_each_source_version_has_its_own_index_and_old_ones_go():
    """An index written by other sources (another branch) is never read: unpickling it could
    name types that no longer exist. The kernel's files of other versions are removed."""
    from pathlib import Path

    from numba.core import caching

    from botlab.sim import robot

    func = robot.arc_step.py_func
    locator = next(loc for cls in caching.CacheImpl._locator_classes
                   if (loc := cls.from_function(func, func.__code__.co_filename)) is not None)
    cache_dir = Path(locator.get_cache_path())
    stale = cache_dir / f"robot.{func.__qualname__}-{func.__code__.co_firstlineno}-000000000000.py311.nbi"
    stale.write_bytes(b"an index of other sources")
    tag = locator.get_disambiguator()
    assert tag.endswith(source_stamp(Path(func.__code__.co_filename)).hex()[:12])
    assert not stale.exists()
