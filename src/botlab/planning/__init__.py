"""Planning: obstacle distance grid, A*, the motion planner node and frontiers."""
