"""Perception: occupancy grid and map files, mapping, action model, sensor model, particle filter, SLAM."""

from pathlib import Path

from botlab.runtime import kernel_cache

# The particle filter's fused kernel compiles in the action and sensor models' kernels: key the
# cache on the whole package so that an edit to either rebuilds it.
kernel_cache.install(Path(__file__).parent, "SlamPackage")
