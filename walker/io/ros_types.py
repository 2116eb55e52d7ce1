"""ROS 2 message type names walker reads and writes (SPEC 1 data flow, SPEC 4 recordings).

One place for the type names of the topics that carry walker's messages (`walker.core.messages`
mirrors their fields): the run log (`walker.io.runlog`) writes them, demonstration bags
(`walker.learn.recordings`) are read by them, and the ROS F/T backend
(`walker.runtime.hardware_io`) subscribes to `WRENCH_STAMPED`. Names are in the
`package/msg/Type` form that rosbag2 stores and `rosbags` type stores index; `python_class`
gives the rclpy import form.
"""

from __future__ import annotations

WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
"""A handle F/T reading (`walker.core.messages.Wrench`)."""

ODOMETRY = "nav_msgs/msg/Odometry"
"""Wheel odometry or ground truth (`walker.core.messages.Odometry`)."""

LASER_SCAN = "sensor_msgs/msg/LaserScan"
"""A lidar scan (`walker.core.messages.LaserScan`)."""

TWIST = "geometry_msgs/msg/Twist"
"""A base velocity command (`walker.core.messages.Command`)."""

JOINT_STATE = "sensor_msgs/msg/JointState"
"""Wheel joint positions and velocities (a velocity source of demonstration bags)."""

STRING = "std_msgs/msg/String"
"""Text: the run log's controller record (JSON) and state name."""

TF_MESSAGE = "tf2_msgs/msg/TFMessage"
"""Coordinate frame transforms (the run log's `/tf`: odom -> base_link, map -> odom)."""

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
"""A static map (the run log's latched `/map`; `walker.world.maps.OccupancyMap`)."""

MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
"""Shapes for a viewer (the simulator's people, `/people/markers`)."""


def python_class(type_name: str) -> tuple[str, str]:
    """(module, class) of a type name for a Python import: "geometry_msgs/msg/Twist" gives
    ("geometry_msgs.msg", "Twist")."""
    package, kind, name = type_name.split("/")
    return f"{package}.{kind}", name
