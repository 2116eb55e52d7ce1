"""Physics engine and simulation clock: a private PyBullet client at a fixed rate (SPEC 10-11).

`SimEngine` owns a PyBullet physics client (DIRECT by default, GUI on request) and never touches
PyBullet's global default client, so several simulations can live in one process. Time is kept as
an integer count of fixed physics steps (240 Hz by default), so the clock does not drift; sensors
and the controller run at their own rates against it (`RateTimer`).

Per-step work that must happen before every physics step (motor lag, external handle forces, which
PyBullet clears after each step) registers as a pre-step callback; the engine calls the callbacks
and then `stepSimulation`, nothing else, to keep the per-step Python overhead small.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

import pybullet as p

from walker.errors import ConfigError, SimulationError

PreStepCallback = Callable[[float], None]
"""Called with the step length dt (s) before each physics step."""


@dataclass(frozen=True)
class EngineConfig:
    """Physics engine settings.

    Attributes:
        time_step_s: fixed physics step, s (1/240 s: PyBullet's tuned default).
        solver_iterations: constraint solver iterations per step (PyBullet's default 50). With
            10 a step costs about 2/3 as much, wall contacts come out the same, but the velocity
            motors converge less: wheel speeds miss their targets by about 0.4 % and a 0.05
            rad/s yaw-rate command falls 4 % short (0.02 % and 0.4 % with 50). The 40 Hz lidar
            costs several times the physics anyway (`benchmarks/bench_sim_engine.py`), so the
            default keeps 50.
        gravity_mps2: magnitude of gravity along -z, m/s^2.
        gui: open PyBullet's GUI instead of running headless (one GUI per process).
        deterministic: ask Bullet for deterministic pair ordering (same inputs, same run).
    """

    time_step_s: float = 1.0 / 240.0
    solver_iterations: int = 50
    gravity_mps2: float = 9.81
    gui: bool = False
    deterministic: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_step_s) and 0 < self.time_step_s <= 0.05):
            raise ConfigError(f"engine.time_step_s must be in (0, 0.05], got {self.time_step_s!r}")
        if not (isinstance(self.solver_iterations, int) and self.solver_iterations >= 1):
            raise ConfigError(
                f"engine.solver_iterations must be an integer >= 1, got {self.solver_iterations!r}"
            )
        if not (math.isfinite(self.gravity_mps2) and self.gravity_mps2 >= 0):
            raise ConfigError(f"engine.gravity_mps2 must be >= 0, got {self.gravity_mps2!r}")


class SimEngine:
    """A private PyBullet client with a fixed-step clock.

    Use as a context manager (or call `close()`) so the client is disconnected.

    Args:
        config: engine settings.

    Raises:
        SimulationError: if PyBullet cannot open a client (e.g. a second GUI).
    """

    def __init__(self, config: EngineConfig | None = None) -> None:
        self.config = config or EngineConfig()
        mode = p.GUI if self.config.gui else p.DIRECT
        cid = p.connect(mode)
        if cid < 0:
            raise SimulationError(
                "cannot open a PyBullet " + ("GUI" if self.config.gui else "DIRECT") + " client"
                + (" (only one GUI per process)" if self.config.gui else "")
            )
        self._cid = cid
        self._steps = 0
        self._pre_step: list[PreStepCallback] = []
        self._dt = self.config.time_step_s
        p.resetSimulation(physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self._dt,
            numSolverIterations=self.config.solver_iterations,
            numSubSteps=0,
            deterministicOverlappingPairs=int(self.config.deterministic),
            # Bullet's cone friction makes the free-swivel caster contacts chatter with a period
            # of two steps (about 3e-4 m/s of velocity jitter, 0.03 N on a handle sensor); the
            # pyramid (two-direction) friction model stays quiet.
            enableConeFriction=0,
            physicsClientId=cid,
        )
        p.setGravity(0.0, 0.0, -self.config.gravity_mps2, physicsClientId=cid)
        if self.config.gui:
            # Rendering while the world is built costs seconds; the builders switch it back on.
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0, physicsClientId=cid)
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=cid)

    # -- identity and time -------------------------------------------------------------------

    @property
    def client_id(self) -> int:
        """The PyBullet physics client id; pass it as `physicsClientId=` to every call."""
        if self._cid < 0:
            raise SimulationError("the simulation engine is closed")
        return self._cid

    @property
    def dt(self) -> float:
        """Physics step length, s."""
        return self._dt

    @property
    def steps(self) -> int:
        """Physics steps taken since creation or the last `reset_clock`."""
        return self._steps

    @property
    def time_s(self) -> float:
        """Simulated time, s (steps x dt, so it never accumulates rounding error)."""
        return self._steps * self._dt

    def reset_clock(self) -> None:
        """Set the simulated time back to zero (the physics state is untouched)."""
        self._steps = 0

    # -- stepping ----------------------------------------------------------------------------

    def add_pre_step(self, callback: PreStepCallback) -> None:
        """Register `callback(dt)` to run before every physics step, in registration order."""
        self._pre_step.append(callback)

    def remove_pre_step(self, callback: PreStepCallback) -> None:
        """Unregister a pre-step callback (no error if it is not registered)."""
        if callback in self._pre_step:
            self._pre_step.remove(callback)

    def step(self, n: int = 1) -> None:
        """Advance the physics by `n` fixed steps (n * dt seconds).

        Args:
            n: number of physics steps, >= 0.

        Raises:
            SimulationError: if the client is closed or PyBullet fails.
        """
        cid = self.client_id
        callbacks = self._pre_step
        dt = self._dt
        step_simulation = p.stepSimulation
        try:
            for _ in range(n):
                for cb in callbacks:
                    cb(dt)
                step_simulation(physicsClientId=cid)
                self._steps += 1
        except p.error as exc:
            raise SimulationError(f"PyBullet step failed at t={self.time_s:.3f} s: {exc}") from exc

    def steps_until(self, t_s: float) -> int:
        """Number of physics steps needed to reach simulated time `t_s` (0 if already there)."""
        # A small tolerance so that t_s = k * dt computed in floating point counts as reached.
        return max(0, math.ceil((t_s - self.time_s) / self._dt - 1e-9))

    def step_until(self, t_s: float) -> int:
        """Step until the simulated time is at or just past `t_s`; returns the steps taken."""
        n = self.steps_until(t_s)
        self.step(n)
        return n

    # -- lifetime ----------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._cid < 0

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self._cid >= 0:
            try:
                p.disconnect(physicsClientId=self._cid)
            except p.error:
                pass  # already gone (e.g. the GUI window was closed)
            self._cid = -1
            self._pre_step.clear()

    def __enter__(self) -> SimEngine:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __del__(self) -> None:
        # Best effort only: an explicit close() or the context manager is the contract.
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown may have torn pybullet down
            pass


class RateTimer:
    """Decides when a periodic task (a sensor, the controller) is due on the physics clock.

    The k-th sample is due at `phase_s + k / rate_hz`; `due(t)` answers True at the first call
    with t at or past that instant. Between physics steps of 1/240 s a 100 Hz task therefore fires
    after 2 or 3 steps, 100 times per simulated second on average, never drifting. If the caller
    falls behind by more than one period the missed samples are dropped, not fired in a burst.

    Args:
        rate_hz: task rate, Hz.
        phase_s: time of the first sample, s.
    """

    def __init__(self, rate_hz: float, phase_s: float = 0.0) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"rate must be a positive number of Hz, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self._phase = float(phase_s)
        self._k = 0

    @property
    def next_due_s(self) -> float:
        """Time of the next sample, s."""
        return self._phase + self._k * self.period_s

    def due(self, t_s: float) -> bool:
        """True once per period: when `t_s` has reached the next sample time."""
        # 1e-9 s tolerance: t = k * dt and k / rate are computed differently in floating point.
        if t_s + 1e-9 < self.next_due_s:
            return False
        self._k = max(self._k + 1, math.floor((t_s - self._phase) * self.rate_hz + 1e-9) + 1)
        return True

    def reset(self, phase_s: float = 0.0) -> None:
        """Restart the schedule with the first sample at `phase_s`."""
        self._phase = float(phase_s)
        self._k = 0
