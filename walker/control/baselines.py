"""Pure admittance, the baseline of a plain force-controlled walker (SPEC 16.3).

The identified admittance (SPEC 3) with its identified damping turns the handle forces into
the command, and nothing else does: no planner, no states, no guidance. It is what a rollator
with motors and force sensors, but no perception, does. Like every plugged controller it runs
behind walker's shield and limits (`walker.control.shielded`), so comparisons show what the
i-Walk planner adds on top of the same safety layer.
"""

from __future__ import annotations

from dataclasses import dataclass

from walker.core.admittance import Admittance
from walker.core.config import WalkerConfig
from walker.core.messages import Command, LaserScan, Odometry, Wrench
from walker.core.wrench import WrenchProcessor


@dataclass(frozen=True)
class AdmittanceRecord:
    """The minimal record (`walker.control.protocol`) with the user's desired velocities."""

    command: Command
    u_d: float
    omega_d: float
    state: str = "normal"


class PureAdmittance:
    """Command = the admittance's desired velocities (module doc)."""

    def __init__(self, config: WalkerConfig) -> None:
        self.config = config
        self.wrench = WrenchProcessor(config.wrench)
        self.admittance = Admittance(config.admittance)

    def tare(self, left: list[Wrench], right: list[Wrench]) -> None:
        self.wrench.tare(left, right)

    def reset(self) -> None:
        self.admittance.reset()

    def desired(self, left: Wrench, right: Wrench, dt: float) -> tuple[float, float]:
        """The user's desired (u_d, omega_d) after this step; zero (and reset) with hands off."""
        inputs = self.wrench.process(left, right)
        if not inputs.hands_on:
            self.admittance.reset()
            return 0.0, 0.0
        d = self.admittance.step(inputs.force_n, inputs.torque_nm, None, dt)
        return d.u_d, d.omega_d

    def step(self, left: Wrench, right: Wrench, scan: LaserScan | None, odometry: Odometry,
             dt: float) -> AdmittanceRecord:
        u_d, omega_d = self.desired(left, right, dt)
        return AdmittanceRecord(Command(u_d, omega_d), u_d, omega_d)
