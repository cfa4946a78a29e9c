"""Planning: obstacle distance grid, A*, the motion planner node and frontiers."""

from pathlib import Path

from botlab.runtime import kernel_cache

# A*'s kernels compile in the floor's helpers: key their cache on those sources too.
kernel_cache.install(Path(__file__).parent, "PlanningPackage")
