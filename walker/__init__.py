"""walker: admittance control and a local planner for assistive robotic rollators.

The core (this package, outside `walker.sim`, `walker.cli` and `walker.hardware`) depends
only on numpy, scipy and PyYAML, so the same controller runs in the simulator, on the robot
and in offline replay.
"""

__version__ = "0.1.0"
