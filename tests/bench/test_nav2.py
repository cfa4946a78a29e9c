"""The nav2 AMCL peer built from the amcl package's sources: both laser models localize on
botlab's arena from a close start (skipped without a compiler or without the sources at hand:
``$BOTLAB_NAV2_SDIST`` or an earlier benchmark's cache; the test does not download)."""

from __future__ import annotations

import math
import os
import shutil

import numpy as np
import pytest

from botlab.bench import nav2
from botlab.slam.synthetic import arena_grid, synthetic_scan

have_sources = bool(os.environ.get("BOTLAB_NAV2_SDIST")) or (nav2.CACHE / f"amcl-{nav2.VERSION}").is_dir() \
    or any(nav2.CACHE.glob("nav2_amcl_*.so"))
pytestmark = pytest.mark.skipif(not (shutil.which("g++") and shutil.which("gcc") and have_sources),
                                reason="no compiler or no amcl sources at hand")


@pytest.mark.parametrize("model", [nav2.BEAM, nav2.LIKELIHOOD_FIELD])
def test_nav2_peer_localizes_on_the_same_map(model):
    grid = arena_grid()
    pose = (-0.2, 0.0, 0.3)
    scan = synthetic_scan(grid, pose, num_rays=290, noise=0.005, rng=np.random.default_rng(1))
    ok = (scan.ranges > 0.15) & (scan.ranges < 5.0)
    start = (pose[0] + 0.05, pose[1] - 0.05, pose[2] + 0.05)
    peer = nav2.Nav2Amcl(model, 500, grid, z_hit=0.9, z_short=0.0, z_max=0.0, z_rand=0.1, sigma_hit=0.05,
                         max_beams=int(ok.sum()), pose=start, variance=0.005, alphas=(0.05,) * 5)
    for _ in range(15):
        peer.update(scan.ranges[ok], scan.angles[ok], 12.0, (0.0, 0.0, 0.0))
    x, y, theta = peer.mean
    # the harness is wired right when nav2's filter closes in from 7 cm off (its own estimate is
    # 3-5 cm out with 500 particles, by build)
    assert math.hypot(x - pose[0], y - pose[1]) < 0.06
    assert abs(theta - pose[2]) < math.radians(3)
