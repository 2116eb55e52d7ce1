"""The controller core (SPEC 1-9 and the safety layer, SPEC 12-13): numpy only.

messages and config, the handle wrenches (wrench), the admittance model, the arc-line path
bundle, the robot-centric grid, clustering, states and cluster selection, the shared
controller, the motion shield, scan validity, state hysteresis, the command limiter, the
differential drive and the `Controller` that ties them into one cycle. It imports nothing
else of walker but `walker.errors`: the simulator, the robot runtime and offline replay all
run this same object.
"""
