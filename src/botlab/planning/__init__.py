"""Planning: obstacle distance grid, A*, the motion planner node and frontiers."""

from pathlib import Path

from botlab.runtime import kernel_cache

# Key each kernel's cache on its module and the botlab modules it imports (see kernel_cache).
kernel_cache.install(Path(__file__).parent, "PlanningPackage")
