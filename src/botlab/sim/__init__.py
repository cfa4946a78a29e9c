"""The simulated MBot: grid worlds, motors, drive, encoders, IMU and a rotating lidar."""
