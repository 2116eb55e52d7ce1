"""Learning the admittance from demonstrations (SPEC 4): recordings (CSV, ROS bags, MCAP),
the identification itself, and synthetic demonstrations for tests and benchmarks."""
