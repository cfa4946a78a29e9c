"""The simulated MBot: grid worlds, motors, drive, encoders, IMU and a rotating lidar."""

from botlab.sim import kernel_cache

kernel_cache.install()
