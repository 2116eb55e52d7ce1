"""When the control loop's cycles start (SPEC 9, `walker.runtime.loop` step 4).

Absolute deadlines `t0 + k T` on the loop's clock (no drift). The loop sleeps until `spin_s`
before each deadline and spins for the rest, because `time.sleep` alone overshoots by 50 µs or
more. The phase follows the F/T frames' arrival, `align_margin_s` after it, so a cycle starts
just after a frame and sends its command with the least latency; it is corrected once a second
by at most 1 ms as the sensor's clock drifts against the host's. A cycle that ends after the
next deadline is an overrun: the missed deadlines are skipped, never run in a burst.
"""

from __future__ import annotations

import math
from collections.abc import Callable

_REALIGN_EVERY = 100  # cycles between phase corrections (1 s at 100 Hz)
_REALIGN_STEP_S = 0.001  # largest phase correction at a time, s
_REALIGN_DEADBAND_S = 0.00025  # phase errors below this are left alone, s


class CycleScheduler:
    """Deadlines, waiting, phase following and overruns of one run.

    Args:
        clock, sleep: the loop's time source and sleep, s.
        rate_hz: cycle rate.
        spin_s: busy-wait this long before each deadline (0: sleep only).
        align_margin_s: start cycles this long after the frames' arrival phase (None: no
            alignment; cycles keep the phase of the first deadline).
    """

    def __init__(self, clock: Callable[[], float], sleep: Callable[[float], None],
                 rate_hz: float, spin_s: float, align_margin_s: float | None) -> None:
        self._clock = clock
        self._sleep = sleep
        self.period = 1.0 / rate_hz
        self._spin = spin_s
        self._margin = align_margin_s
        self.t0 = 0.0
        self.k = 0
        self.overruns = 0
        self._prev_start = 0.0
        self._sin = self._cos = 0.0  # circular mean of the frames' arrival phase
        self._n = 0

    def first_deadline(self, newest_frame_stamps: list[float]) -> float:
        """Set and return the first deadline: `align_margin_s` after the newest frame's phase
        (now, when there is no frame or no alignment)."""
        now = self._clock()
        if self._margin is None or not newest_frame_stamps:
            self.t0 = now
        else:
            phase = max(newest_frame_stamps) + self._margin
            self.t0 = phase + math.ceil((now - phase) / self.period) * self.period
        self.k = 0
        self._prev_start = self.t0 - self.period
        return self.t0

    def wait(self) -> tuple[float, float, float]:
        """Wait for the next deadline; returns (start, deadline, time since the last start)."""
        clock = self._clock
        deadline = self.t0 + self.k * self.period
        wait = deadline - clock() - self._spin
        if wait > 0:
            self._sleep(wait)
        while clock() < deadline:
            pass
        start = clock()
        dt = start - self._prev_start
        self._prev_start = start
        return start, deadline, dt

    def frame_seen(self, start: float, newest_stamp: float) -> None:
        """A cycle that started at `start` used a frame stamped `newest_stamp` (its phase)."""
        if self._margin is None:
            return
        angle = math.tau * ((start - newest_stamp) % self.period) / self.period
        self._sin += math.sin(angle)
        self._cos += math.cos(angle)
        self._n += 1

    def cycle_ended(self, end: float) -> None:
        """Advance to the next deadline: follow the frames' phase, skip missed deadlines."""
        self.k += 1
        period = self.period
        if (self._margin is not None and self.k % _REALIGN_EVERY == 0
                and self._n >= _REALIGN_EVERY // 4):
            # The age of the newest frame at the cycle start should be the margin. Small
            # steps, so no cycle is much shorter or longer.
            age = (math.atan2(self._sin, self._cos) / math.tau * period) % period
            error = math.remainder(age - self._margin, period)
            if abs(error) > _REALIGN_DEADBAND_S:
                self.t0 -= max(-_REALIGN_STEP_S, min(_REALIGN_STEP_S, error))
            self._sin = self._cos = 0.0
            self._n = 0
        if end > self.t0 + self.k * period:
            self.overruns += 1
            self.k = math.floor((end - self.t0) / period) + 1
