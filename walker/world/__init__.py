"""The world around the robot: map_server maps, the exact grid ray caster, the lidar beam model,
and `walker plan`'s single planning cycle on a map (SPEC 5-7, 12.2)."""
