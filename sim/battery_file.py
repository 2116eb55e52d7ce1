"""A battery's results file (SPEC 16.5): one JSON line per finished run, safe to kill.

Each line is `{"key": TaskKey.to_json(), "run": RunResult.to_json()}`, appended as soon as the
run finishes, flushed and fsynced, so a battery killed at any moment (SIGKILL, power loss)
leaves every finished run on disk. A kill in the middle of a write can leave a cut last line:
it has no newline. `repair_cut_tail` drops it (truncating the file back to the last complete
line); that run is run again on `--resume`, every other is kept, none is repeated.

Reading checks every line against the battery being run: a line that is not JSON, or names a
run that is not one of the battery's tasks (another scenario, seed, controller, setting,
duration or configuration), or repeats one, is an error naming the file and line. The file is
locked while a battery writes it, so two batteries never append to the same file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from walker.errors import InputError
from walker.sim.battery_tasks import BatteryTask, TaskKey
from walker.sim.sweep import setting_label

try:  # the lock is advisory, and POSIX only
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX
    fcntl = None  # type: ignore[assignment]


def repair_cut_tail(path: Path) -> int:
    """Drop a cut last line (one without its newline); the bytes dropped (0 if none).

    A last line without a newline that still parses as JSON was complete (only the newline
    was not written): it is kept and its newline added.
    """
    with open(path, "r+b") as f:
        data = f.read()
        if not data or data.endswith(b"\n"):
            return 0
        start = data.rfind(b"\n") + 1
        try:
            json.loads(data[start:])
        except ValueError:
            f.truncate(start)
            f.flush()
            os.fsync(f.fileno())
            return len(data) - start
        f.write(b"\n")
        f.flush()
        os.fsync(f.fileno())
        return 0


class TaskIndex:
    """The tasks of a battery by key, and what to say of a key that is not one of them."""

    def __init__(self, tasks: Sequence[BatteryTask]) -> None:
        self.keys = {task.key for task in tasks}
        self.scenarios = {task.key.scenario: task.key.duration_s for task in tasks}
        self.seeds = {task.seed for task in tasks}
        self.controllers = {task.controller for task in tasks}
        self.settings = {task.key.setting for task in tasks}
        self.configs = {(task.key.setting, task.key.config) for task in tasks}

    def why_not(self, key: TaskKey) -> str:
        """Which part of `key` this battery does not have."""
        if key.scenario not in self.scenarios:
            return (f"scenario {key.scenario!r} is not in this battery "
                    f"({', '.join(self.scenarios)})")
        if key.seed not in self.seeds:
            return (f"seed {key.seed} is not among this battery's seeds "
                    f"{min(self.seeds)}-{max(self.seeds)}")
        if key.controller not in self.controllers:
            return (f"controller {key.controller!r}: this battery runs "
                    f"{', '.join(sorted(self.controllers))}")
        if key.setting not in self.settings:
            labels = sorted(setting_label(setting) for setting in self.settings)
            shown = ", ".join(labels[:3]) + (", ..." if len(labels) > 3 else "")
            return (f"it ran with {setting_label(key.setting)}, not one of this battery's "
                    f"settings ({shown})")
        if key.duration_s != self.scenarios[key.scenario]:
            return (f"it ran {key.duration_s:g} s of simulated time, this battery runs "
                    f"{key.scenario} for {self.scenarios[key.scenario]:g} s (--duration)")
        if (key.setting, key.config) not in self.configs:
            return "it ran another configuration (--config, --params or another walker version)"
        return "it is not one of this battery's tasks"


def read_runs(path: Path, tasks: Sequence[BatteryTask]) -> dict[TaskKey, dict[str, Any]]:
    """The runs in a results file by key, each checked against `tasks` (module doc)."""
    index = TaskIndex(tasks)
    runs: dict[TaskKey, dict[str, Any]] = {}
    lines: dict[TaskKey, int] = {}
    with open(path, encoding="utf-8", errors="strict") as f:
        try:
            text = f.read()
        except UnicodeDecodeError:
            raise InputError(f"{path}: not a battery results file (not UTF-8 text)") from None
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path} line {number}"
        try:
            record = json.loads(line)
        except ValueError as exc:
            raise InputError(f"{where}: not a JSON line of a battery results file "
                             f"({exc})") from None
        if not (isinstance(record, dict) and isinstance(record.get("run"), dict)
                and "key" in record):
            raise InputError(f"{where}: expected an object with 'key' and 'run' "
                             "(a line of walker sim battery --out)")
        try:
            key = TaskKey.from_json(record["key"])
        except ValueError as exc:
            raise InputError(f"{where}: {exc}") from None
        if key not in index.keys:
            raise InputError(f"{where}: {key.describe()} is from another battery: "
                             f"{index.why_not(key)}; resume with the options that started "
                             "the file, or choose a new --out file")
        if key in runs:
            raise InputError(f"{where}: {key.describe()} is already on line {lines[key]}")
        run = record["run"]
        if run.get("scenario") != key.scenario or run.get("seed") != key.seed:
            raise InputError(f"{where}: the run is of {run.get('scenario')!r} seed "
                             f"{run.get('seed')!r}, its key says {key.describe()}")
        runs[key] = run
        lines[key] = number
    return runs


@dataclass
class BatteryFile:
    """A results file open for appending, with the runs it already held.

    Attributes:
        path: the file.
        runs: the runs in it when opened, by key (empty for a new file).
        dropped_bytes: the length of a cut last line dropped when it was opened (0: none).
    """

    path: Path
    runs: dict[TaskKey, dict[str, Any]] = field(default_factory=dict)
    dropped_bytes: int = 0
    _file: IO[bytes] | None = field(default=None, repr=False)

    def append(self, key: TaskKey, run: dict[str, Any]) -> None:
        """Write one run as one line, on disk before this returns (module doc)."""
        if self._file is None:
            raise ValueError(f"{self.path}: closed")
        line = json.dumps({"key": key.to_json(), "run": run}, allow_nan=False,
                          separators=(",", ":"))
        # One write of the whole line: a kill leaves it whole or cut, never interleaved.
        self._file.write(line.encode() + b"\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> BatteryFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _locked(f: IO[bytes], path: Path) -> None:
    if fcntl is None:
        return
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise InputError(f"{path}: another battery is writing this file") from None


def _fsync_folder(path: Path) -> None:
    """Make a new file's name durable too (its folder's entry), where the OS allows it."""
    try:
        fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def open_battery_file(path: str | Path, tasks: Sequence[BatteryTask],
                      resume: bool = False) -> BatteryFile:
    """Open `path` to append the runs of `tasks` (module doc).

    Without `resume` the file must not exist (a results file is never overwritten). With
    `resume` an existing file is repaired (`repair_cut_tail`) and read (`read_runs`); a
    missing one is started.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"--out {path}: is a folder; expected a .jsonl file")
    if not resume or not path.exists():
        try:
            f = open(path, "xb")  # noqa: SIM115 - kept open by the BatteryFile
        except FileExistsError:
            raise InputError(f"--out {path}: already exists; pass --resume to continue it, "
                             "or choose a new file") from None
        except OSError as exc:
            raise InputError(f"--out {path}: cannot create ({exc.strerror or exc})") from None
        _locked(f, path)
        _fsync_folder(path)
        return BatteryFile(path, _file=f)
    try:
        f = open(path, "ab")  # noqa: SIM115 - kept open by the BatteryFile
    except OSError as exc:
        raise InputError(f"--out {path}: cannot open ({exc.strerror or exc})") from None
    _locked(f, path)  # before the repair: a battery still writing it must not be cut
    try:
        dropped = repair_cut_tail(path)
        runs = read_runs(path, tasks)
    except BaseException:
        f.close()
        raise
    return BatteryFile(path, runs, dropped, f)
