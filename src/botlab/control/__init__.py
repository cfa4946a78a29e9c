"""Acting: motor calibration, wheel-speed controller, odometry and gyrodometry, the velocity
controller, the firmware loop that composes them, and the motion controller (path follower)."""
