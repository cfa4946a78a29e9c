"""Perception: occupancy grid and map files, mapping, action model, sensor model, particle filter, SLAM."""

from pathlib import Path

from botlab.runtime import kernel_cache

# Key each kernel's cache on its module and the botlab modules it imports (it compiles in
# their kernels and constants), so that an edit rebuilds exactly the kernels that can see it.
kernel_cache.install(Path(__file__).parent, "SlamPackage")
