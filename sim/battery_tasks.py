"""The tasks of a battery and the keys that name them (SPEC 16.5).

A battery is settings x scenarios x seeds: one `BatteryTask` per run, in that order. Its
`TaskKey` names the run in a results file (`walker.sim.battery_file`) and is what `--resume`
matches: the scenario, the seed, the controller, the sweep setting, and, so that a file is
never continued with runs that are not comparable, the simulated duration and a digest of the
effective configuration (a different `--config`, `--params` or software default changes it).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from walker.control.loading import DEFAULT as DEFAULT_CONTROLLER
from walker.control.loading import controller_class
from walker.core.config import WalkerConfig, config_to_dict
from walker.errors import InputError
from walker.sim.scenario import Scenario
from walker.sim.sweep import Setting, setting_json, setting_label

SettingValues = tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class TaskKey:
    """What names one run of a battery (module doc). `setting` is sorted by key, so the order
    of the `--sweep` options does not matter; list values are tuples."""

    scenario: str
    seed: int
    controller: str
    setting: SettingValues
    duration_s: float
    config: str

    def to_json(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "seed": self.seed, "controller": self.controller,
                "setting": setting_json(self.setting),
                "duration_s": self.duration_s, "config": self.config}

    @classmethod
    def from_json(cls, data: Any) -> TaskKey:
        """The key of a results-file line; ValueError saying what is wrong with it."""
        if not isinstance(data, dict):
            raise ValueError(f"the key is a {type(data).__name__}, not an object")
        expected = {"scenario": str, "seed": int, "controller": str, "setting": dict,
                    "duration_s": (int, float), "config": str}
        for name, kind in expected.items():
            value = data.get(name)
            if not isinstance(value, kind) or isinstance(value, bool):
                raise ValueError(f"the key has no valid {name!r} (got {value!r})")
        setting = tuple(sorted((str(k), tuple(v) if isinstance(v, list) else v)
                               for k, v in data["setting"].items()))
        return cls(data["scenario"], data["seed"], data["controller"], setting,
                   float(data["duration_s"]), data["config"])

    def describe(self) -> str:
        """`wall-diagonal seed 3` (with the controller and setting when not the defaults)."""
        text = f"{self.scenario} seed {self.seed}"
        if self.controller != DEFAULT_CONTROLLER:
            text += f" controller {self.controller}"
        if self.setting:
            text += " " + setting_label(self.setting)
        return text


@dataclass(frozen=True)
class BatteryTask:
    """One run of a battery: the scenario (its duration already set), the seed, the
    controller spec and the sweep setting with its configuration."""

    scenario: Scenario
    seed: int
    config: WalkerConfig
    controller: str = DEFAULT_CONTROLLER
    setting: SettingValues = ()
    config_digest: str = ""

    @property
    def key(self) -> TaskKey:
        return TaskKey(self.scenario.name, self.seed, self.controller,
                       tuple(sorted(self.setting)), float(self.scenario.duration_s),
                       self.config_digest or config_digest(self.config))


def config_digest(config: WalkerConfig) -> str:
    """A short hash of every value of a configuration (equal configurations, equal digests)."""
    text = json.dumps(config_to_dict(config), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def battery_tasks(scenarios: Sequence[Scenario], seeds: int, settings: Sequence[Setting], *,
                  controller: str = DEFAULT_CONTROLLER,
                  duration_s: float | None = None) -> list[BatteryTask]:
    """Settings x scenarios x seeds 0..seeds-1, in that order (module doc).

    `duration_s` overrides every scenario's duration. A scenario listed twice (or by a name
    and an alias) is refused: its runs would have the same keys. The controller is imported
    once here, so a wrong spec is refused before any run.
    """
    controller_class(controller)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise InputError(f"--seeds must be an integer >= 1, got {seeds!r}")
    names: set[str] = set()
    for sc in scenarios:
        if sc.name in names:
            raise InputError(f"scenario {sc.name!r} is listed twice")
        names.add(sc.name)
    if duration_s is not None:
        scenarios = [sc.with_duration(duration_s) for sc in scenarios]
    tasks = []
    for setting in settings:
        digest = config_digest(setting.config)
        tasks += [BatteryTask(sc, seed, setting.config, controller, setting.values, digest)
                  for sc in scenarios for seed in range(seeds)]
    return tasks
