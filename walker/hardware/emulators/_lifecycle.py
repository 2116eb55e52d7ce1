"""The start/stop/context-manager part every threaded emulator shares."""

from __future__ import annotations

import os
import select
import threading
from typing import Any


class ThreadedEmulator:
    """An emulator serving from one daemon thread (`_run`) until `_stop` is set.

    Subclasses set `self._stop` (an Event) and `self._thread = None` in `__init__`, implement
    `_run`, and release their transport in `_close_transport`.
    """

    thread_name = "emulator"
    _stop: threading.Event
    _thread: threading.Thread | None

    def start(self) -> Any:
        self._thread = threading.Thread(target=self._run, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close_transport()

    def __enter__(self) -> Any:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:  # pragma: no cover - every emulator overrides it
        raise NotImplementedError

    def _close_transport(self) -> None:
        """Release the emulator's end of its transport (pty, socket)."""


class PtyEmulator(ThreadedEmulator):
    """A threaded emulator on a pseudo-terminal pair (`self._master`, `self._slave`)."""

    _master: int
    _slave: int

    def _close_transport(self) -> None:
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def _read_into(self, rx: bytearray, timeout_s: float) -> bool | None:
        """Wait up to `timeout_s` for bytes from the driver and append them to `rx`.

        Returns True when something was read, False when nothing came, None when the pty is
        gone (the emulator should stop serving).
        """
        try:
            readable, _, _ = select.select([self._master], [], [], timeout_s)
        except (OSError, ValueError):
            return None
        if not readable:
            return False
        try:
            rx.extend(os.read(self._master, 4096))
        except (BlockingIOError, OSError):
            pass
        return True
