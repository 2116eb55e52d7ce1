"""walker: admittance control and a local planner for assistive robotic rollators.

Packages by concern (README "Architecture"; the layering is checked by import-linter):

    core      the controller (SPEC 1-9, 12-13), numpy only
    world     maps, ray casting, the beam model, `walker plan`'s cycle
    learn     recordings and identification (SPEC 4)
    io        run logs (MCAP) and ROS type names
    viz       figures
    runtime   the control loop every runner shares, robot profiles, the hardware IO
    hardware  device drivers and their protocol emulators
    sim       the PyBullet environment and harness (folder `sim/`)
    cli       the typer app (folder `cli/`)

`walker.errors` (the one error tree) and `walker.optional` (optional imports) serve them all.
"""

__version__ = "0.1.0"
