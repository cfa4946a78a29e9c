"""Perception: occupancy grid and map files, mapping, action model, sensor model, particle filter, SLAM."""
