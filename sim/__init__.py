"""PyBullet physics harness for the rollator (SPEC 10-11); the only package that imports pybullet.

Modules: `engine` (client and fixed-step clock), `world` (floor, walls, friction patches from an
occupancy map), `rollator` (robot, drive, ground truth), `sensors` (handle F/T, odometry, lidar),
`rollator_params` (every physical parameter and the closed-form passive dynamics) and
`rollator_urdf` (the URDF generated from them).
"""
