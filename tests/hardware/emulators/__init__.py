"""Protocol-level device emulators for the i-Walk drivers (SPEC 11).

Each emulator speaks the device's wire protocol on a local transport (a pty, a loopback TCP
socket or python-can's `virtual` bus), runs in a daemon thread, is bounded in time (it stops
itself after `max_lifetime_s`) and offers fault injection. They are written independently of
the drivers (own CRC and encoders) so that a codec bug in a driver does not cancel out.
"""
