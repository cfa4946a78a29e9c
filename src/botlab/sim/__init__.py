"""The simulated MBot: grid worlds, motors, drive, encoders, IMU and a rotating lidar."""

from pathlib import Path

from botlab.runtime import kernel_cache

# The per-period kernel compiles in the lidar, motor, drive, sensor and world kernels: key the
# cache on the whole package so that an edit to any of them rebuilds it.
kernel_cache.install(Path(__file__).parent, "SimPackage")
