"""Rigid motions of the plane, SE(2), on arrays of poses ``[..., 3] = (x, y, theta)``.

``compose(a, b)`` is ``a ⊕ b`` (b expressed in a's frame, carried into a's parent frame);
``between(a, b) = inverse(a) ⊕ b`` is the motion from a to b seen from a (Lu and Milios'
relative pose). Angles come out wrapped to (-pi, pi].
"""

from __future__ import annotations

import numpy as np

from botlab.messages import wrap_angle


def _arr(p) -> np.ndarray:
    return np.asarray(p, dtype=float)


def compose(a, b) -> np.ndarray:
    """``a ⊕ b``: the pose b, given in frame a, expressed in a's parent frame."""
    a, b = _arr(a), _arr(b)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def inverse(a) -> np.ndarray:
    """``a^-1``, so that ``compose(a, inverse(a))`` is the identity."""
    a = _arr(a)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def between(a, b) -> np.ndarray:
    """``a^-1 ⊕ b``: where b lies as seen from a."""
    return compose(inverse(a), b)
