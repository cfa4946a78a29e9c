"""Every LCM channel name botlab uses, in one place (the MBot's own names).

Angle conventions carried on each channel:
- ``LIDAR``: ``thetas`` are the robot's convention, clockwise from the lidar's forward axis, in
  [0, 2*pi), as the RPLidar driver reports them. Convert with :func:`botlab.messages.lidar_ccw_angles`.
- every pose channel (``ODOMETRY``, ``TRUE_POSE``, ``SLAM_POSE``, paths, particles): x forward,
  y left, theta counter-clockwise, wrapped to (-pi, pi].
"""

LIDAR = "LIDAR"
ODOMETRY = "ODOMETRY"
RESET_ODOMETRY = "RESET_ODOMETRY"
MBOT_MOTOR_COMMAND = "MBOT_MOTOR_COMMAND"
MBOT_MOTOR_PWM = "MBOT_MOTOR_PWM"  # raw duty cycles [left, right] for calibration (botlab's own)
MBOT_ENCODERS = "MBOT_ENCODERS"
MBOT_IMU = "MBOT_IMU"
MBOT_TIMESYNC = "MBOT_TIMESYNC"
MBOT_WHEEL_SPEEDS = "MBOT_WHEEL_SPEEDS"  # measured wheel speeds for plots (botlab's own)
TRUE_POSE = "TRUE_POSE"
SLAM_MAP = "SLAM_MAP"
SLAM_POSE = "SLAM_POSE"
SLAM_PARTICLES = "SLAM_PARTICLES"
SLAM_STATUS = "SLAM_STATUS"  # slam_status_t: lost / converged (botlab's own)
CONTROLLER_PATH = "CONTROLLER_PATH"
EXPLORATION_STATUS = "EXPLORATION_STATUS"
EXPLORATION_COMMAND = "EXPLORATION_COMMAND"  # start / stop / reset from the GUI (botlab's own)
PATH_REQUEST = "PATH_REQUEST"
BOTGUI_GOAL = "BOTGUI_GOAL"
MAEBOT_ENCODERS = "MAEBOT_ENCODERS"  # maebot_encoder_t: the 2017 Maebot's encoder totals (legacy logs)
RPLIDAR_LASER = "RPLIDAR_LASER"      # lidar_t: the lab's older name for LIDAR (its real robot log)

ALL = (
    LIDAR, ODOMETRY, RESET_ODOMETRY, MBOT_MOTOR_COMMAND, MBOT_MOTOR_PWM, MBOT_ENCODERS, MBOT_IMU,
    MBOT_TIMESYNC, MBOT_WHEEL_SPEEDS, TRUE_POSE, SLAM_MAP, SLAM_POSE, SLAM_PARTICLES, SLAM_STATUS,
    CONTROLLER_PATH, EXPLORATION_STATUS, EXPLORATION_COMMAND, PATH_REQUEST, BOTGUI_GOAL,
    MAEBOT_ENCODERS,
)

# The channel set the lab's legacy simulator logs carried (see the .jlp channel lists).
LAB_LOG_CHANNELS = (
    LIDAR, MBOT_ENCODERS, MBOT_IMU, MBOT_MOTOR_COMMAND, MBOT_TIMESYNC, ODOMETRY, TRUE_POSE,
    CONTROLLER_PATH,
)

# The lab's older names, read as botlab's where a log lacks botlab's (old -> new).
LEGACY_NAMES = {RPLIDAR_LASER: LIDAR}
