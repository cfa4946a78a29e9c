"""A bare particle filter in one compiled function: the floor that ``botlab bench pf`` holds
botlab's update to (on one thread, same map table, rays and particle count).

One update is what the textbook's MCL does and nothing more (Thrun, Probabilistic Robotics,
table 8.2 with the odometry motion model of table 5.6 and the likelihood field of table 6.3):
systematic resampling, one odometry sample per particle, the summed log-likelihood of the rays
read from the same table botlab's sensor model reads, normalisation, the weighted mean. No
random-particle injection, no cluster estimate, no effective-sample-size test, no Python
between the steps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True)
def bare_update(cloud, w, noise, u, motion, rays, field, out):
    """One update of the cloud (:class:`~botlab.slam.particle_filter.Cloud` and weights ``w``,
    in place); ``noise`` (3, n) standard normals, ``u`` uniform in [0, 1), ``motion`` (rot1,
    trans, rot2, their sigmas), the end points of the
    :class:`~botlab.slam.sensor_model.Rays` read from the
    :class:`~botlab.slam.sensor_model.Field`; ``out`` gets the weighted mean pose."""
    x, y, t = cloud.x, cloud.y, cloud.theta
    ex, ey = rays.ex, rays.ey
    table, width, height = field.table, field.width, field.height
    ox, oy, cpm = field.origin_x, field.origin_y, field.cells_per_meter
    n = x.size
    rot1, trans, rot2, s1, st, s2 = motion
    px, py, pt = x.copy(), y.copy(), t.copy()
    logw = np.empty(n)
    c = w[0]
    j = 0
    outside = width * height
    for i in range(n):
        target = (u + i) / n
        while target > c and j < n - 1:
            j += 1
            c += w[j]
        r1 = rot1 + s1 * noise[0, i]
        tr = trans + st * noise[1, i]
        r2 = rot2 + s2 * noise[2, i]
        a = pt[j] + r1
        xi = px[j] + tr * math.cos(a)
        yi = py[j] + tr * math.sin(a)
        ti = a + r2
        x[i], y[i], t[i] = xi, yi, ti
        gx = np.float32((xi - ox) * cpm)
        gy = np.float32((yi - oy) * cpm)
        co = np.float32(math.cos(ti))
        si = np.float32(math.sin(ti))
        total = np.float32(0.0)
        for k in range(ex.size):
            qx = gx + co * ex[k] - si * ey[k]
            qy = gy + si * ex[k] + co * ey[k]
            inside = (qx >= 0) & (qx < width) & (qy >= 0) & (qy < height)
            total += table[np.int64(qy) * width + np.int64(qx) if inside else outside]
        logw[i] = total
    m = logw.max()
    s = 0.0
    for i in range(n):
        w[i] = math.exp(logw[i] - m)
        s += w[i]
    mx = my = ms = mc = 0.0
    for i in range(n):
        w[i] /= s
        mx += w[i] * x[i]
        my += w[i] * y[i]
        ms += w[i] * math.sin(t[i])
        mc += w[i] * math.cos(t[i])
    out[0], out[1], out[2] = mx, my, math.atan2(ms, mc)
