"""Bridges to the rest of the 2D SLAM world: CARMEN logs (the classic datasets), ROS 1 / ROS 2
bags, Foxglove / Lichtblick MCAP files, and the map and trajectory metrics that SLAM benchmarks
report where no ground-truth world exists."""
