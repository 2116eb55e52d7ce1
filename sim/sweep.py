"""Parameter sweeps of a battery (SPEC 16.5): `--sweep KEY=V1,V2,...` over configuration keys.

KEY is a dotted path into the configuration's sections, as in the YAML configuration file
(`voting.lead_ratio`, `clusters.c_sep`); the values are YAML scalars (a list such as
`[2.0, 4.0]` for a list-valued key: commas inside brackets do not split values). Several axes
make their cross product, one `Setting` each. Every setting is built by the configuration
loader (`walker.core.config.config_from_dict`) over the base configuration before anything
runs, so a wrong key or value gets the loader's error, naming the key and what was expected.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import yaml

# The loader of configuration files, so that a value reads as it would in one (`1e-3` is a
# number there, a string to plain PyYAML).
from walker.core.config import WalkerConfig, _Loader, config_from_dict, config_to_dict
from walker.errors import ConfigError, InputError

SWEEP_FORM = "KEY=V1,V2,... with KEY a configuration key such as voting.lead_ratio"


@dataclass(frozen=True)
class SweepAxis:
    """One `--sweep` option: a configuration key and the values to run it at (as parsed)."""

    key: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Setting:
    """One point of a sweep: its values, as the configuration holds them, and the configuration.

    `values` is ((key, value), ...) in the order of the `--sweep` options; empty without a
    sweep (the base configuration). List values are tuples, float keys hold floats (`2` given
    for `voting.lead_ratio` is 2.0), so equal settings compare equal however they were typed.
    """

    values: tuple[tuple[str, Any], ...]
    config: WalkerConfig

    @property
    def label(self) -> str:
        return setting_label(self.values)


def setting_label(values: Sequence[tuple[str, Any]]) -> str:
    """`voting.lead_ratio=1.5 clusters.c_sep=2`; "base configuration" without a sweep."""
    if not values:
        return "base configuration"
    return " ".join(f"{key}={format_value(value)}" for key, value in values)


def setting_json(values: Sequence[tuple[str, Any]]) -> dict[str, Any]:
    """{key: value} of a setting, lists as JSON lists."""
    return {key: list(v) if isinstance(v, tuple) else v for key, v in values}


def format_value(value: Any) -> str:
    """A setting's value as one would type it back (`1.5`, `true`, `[2.0, 4.0]`)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return repr(value) if isinstance(value, float) else str(value)


def split_values(text: str) -> list[str]:
    """`1.2,1.5` -> ['1.2', '1.5']; commas inside [] or {} belong to the value."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def parse_sweep_option(text: str) -> SweepAxis:
    """`voting.lead_ratio=1.2,1.5` -> SweepAxis('voting.lead_ratio', (1.2, 1.5)).

    Only the form is checked here (KEY=, non-empty values, YAML that parses); whether the key
    exists and the values fit is the configuration loader's to say (`sweep_settings`).
    """
    key, sep, rest = text.partition("=")
    key = key.strip()
    if not sep or not key or not rest.strip():
        raise InputError(f"--sweep {text!r}: expected {SWEEP_FORM}")
    if any(not part for part in key.split(".")):
        raise InputError(f"--sweep {text!r}: {key!r} is not a dotted key such as "
                         "voting.lead_ratio")
    values = []
    for raw in split_values(rest):
        if not raw:
            raise InputError(f"--sweep {text!r}: an empty value; expected {SWEEP_FORM}")
        try:
            values.append(yaml.load(raw, Loader=_Loader))  # noqa: S506 - a SafeLoader subclass
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise InputError(f"--sweep {key}: value {raw!r} is not a YAML scalar "
                             f"({problem})") from None
    return SweepAxis(key, tuple(values))


def parse_sweep(options: Sequence[str]) -> list[SweepAxis]:
    """Every `--sweep` option; a key given twice is refused (its product would repeat runs)."""
    axes = [parse_sweep_option(text) for text in options]
    seen: set[str] = set()
    for axis in axes:
        if axis.key in seen:
            raise InputError(f"--sweep {axis.key}: given twice; list all its values in one "
                             "--sweep option")
        seen.add(axis.key)
    return axes


def _overlay(data: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A copy of the nested dict `data` with `key` (dotted) set to `value`.

    Unknown sections and keys are left for the loader to refuse with its "did you mean";
    only a path that runs through a setting, or stops at a section, is refused here.
    """
    parts = key.split(".")
    out = dict(data)
    node = out
    for depth, part in enumerate(parts[:-1]):
        child = node.get(part, {})
        if not isinstance(child, dict):
            where = ".".join(parts[:depth + 1])
            raise ConfigError(f"--sweep {key}: {where} is a setting, not a section")
        node[part] = dict(child)
        node = node[part]
    if isinstance(node.get(parts[-1]), dict):
        raise ConfigError(f"--sweep {key}: {key} is a section; sweep one of its keys, such "
                          f"as {key}.{next(iter(node[parts[-1]]), 'KEY')}")
    node[parts[-1]] = value
    return out


def _held(config: WalkerConfig, key: str) -> Any:
    """The value the configuration holds at dotted `key`."""
    return functools.reduce(getattr, key.split("."), config)


def _build(base: dict[str, Any], values: Sequence[tuple[str, Any]],
           where: str = "--sweep:") -> WalkerConfig:
    data = base
    for key, value in values:
        data = _overlay(data, key, value)
    return config_from_dict(data, where)


def sweep_settings(axes: Sequence[SweepAxis], base: WalkerConfig) -> list[Setting]:
    """The cross product of the axes over `base`, every setting validated (module doc).

    Each value is first tried alone, so an error names that key and value; then each
    combination, for the checks across keys (`states.assist_exit_frac` must not exceed
    `shared.phi_assist_frac`, ...). Values equal once read (`2` and `2.0` for a float) are
    refused: the same runs twice. Without axes, one setting: the base configuration.
    """
    if not axes:
        return [Setting((), base)]
    base_data = config_to_dict(base)
    held_axes: list[list[Any]] = []
    for axis in axes:
        held: list[Any] = []
        for value in axis.values:
            config = _build(base_data, [(axis.key, value)])
            value_held = _held(config, axis.key)
            if value_held in held:
                raise InputError(f"--sweep {axis.key}: the value {format_value(value_held)} "
                                 "is given twice")
            held.append(value_held)
        held_axes.append(held)
    keys = [axis.key for axis in axes]
    settings = []
    for combo in itertools.product(*held_axes):
        values = tuple(zip(keys, combo, strict=True))
        label = Setting(values, base).label
        settings.append(Setting(values, _build(base_data, values, f"--sweep {label}:")))
    return settings
