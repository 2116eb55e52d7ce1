"""Pluggable controllers (SPEC 16): the Protocol a controller implements, the safety wrapper
every plugged controller runs behind, the loader of `--controller package.module:Class`, and
the baselines shipped with walker (pure admittance, a dynamic-window shared controller)."""
