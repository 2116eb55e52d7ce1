"""Run logs (ROS 2 bags in MCAP storage, `walker run --log` and `walker sim --log`), the live
view that serves the same messages to Foxglove (`--live`), and the ROS message type names they
and the recordings share."""
