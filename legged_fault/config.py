"""Dataclass configs: dotted-key overrides, validation errors that name the allowed values."""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Collection, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch


class ConfigError(ValueError):
    """Bad user input: the message is one line naming the problem and the allowed values."""


def check_range(name: str, lo_hi: tuple[float, float]) -> None:
    lo, hi = lo_hi
    if lo > hi:
        raise ConfigError(f"{name}: min {lo} > max {hi}; a range is (min, max) with min <= max")


def check_choice(name: str, value: str, allowed: Collection[str]) -> None:
    if value not in allowed:
        raise ConfigError(f"{name} {value!r} is unknown; allowed: {', '.join(allowed)}")


def check_share(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ConfigError(f"{name} must be in [0, 1], got {value}")


def check_positive(name: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{name} must be > 0, got {value}")


def named_weights(key: str, value: Sequence[float] | dict[str, float], names: Sequence[str], noun: str,
                  check_name: Callable[[str], object]) -> tuple[float, ...]:
    """Weights >= 0 with a positive sum, one per name in `names` order, from a sequence or a dict by
    name (the names it leaves out weigh 0); `check_name` rejects an unknown name in one line."""
    if isinstance(value, dict):
        for name in value:
            check_name(name)
        value = tuple(value.get(name, 0.0) for name in names)
    weights = tuple(float(w) for w in value)
    if len(weights) != len(names) or min(weights) < 0 or not sum(weights) > 0:
        raise ConfigError(f"{key} {value} must be {len(names)} weights >= 0 with a positive sum, "
                          f"in the order {', '.join(names)} (or a dict by {noun} name)")
    return weights


def check_device(device: str) -> torch.device:
    """The torch.device named cpu, cuda or cuda:N, refused in one line where torch cannot use it."""
    import torch  # here: the config module stays light

    if not re.fullmatch(r"cpu|cuda(:\d+)?", device):
        raise ConfigError(f"device {device!r} is unknown; allowed: cpu, cuda, cuda:N")
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device cuda was asked for but torch sees no CUDA device; allowed here: cpu")
    if dev.type == "cuda" and (dev.index or 0) >= torch.cuda.device_count():
        raise ConfigError(f"device {device} was asked for but torch sees {torch.cuda.device_count()} CUDA devices")
    return dev


def check_out_path(name: str, out: str, suffixes: tuple[str, ...]) -> Path:
    """An output file named by option `name`: one of `suffixes`, in a folder that exists."""
    path = Path(out)
    if path.suffix.lower() not in suffixes:
        raise ConfigError(f"{name} {out!r} has an unknown extension; allowed: {', '.join(suffixes)}")
    if not path.parent.resolve().is_dir():
        raise ConfigError(f"{name} {out!r}: folder {str(path.parent)!r} does not exist")
    return path


def field_names(cfg: Any) -> list[str]:
    """A config node's keys: a dataclass's fields, or a dict's keys (reward terms, their params)."""
    if isinstance(cfg, dict):
        return [str(k) for k in cfg]
    return [f.name for f in dataclasses.fields(cfg)] if dataclasses.is_dataclass(cfg) else []


def parse_value(key: str, text: str, current: Any) -> Any:
    """Parse a command-line value for `key` into the type of the value it replaces."""
    kind = type(current)
    if isinstance(current, bool):
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"{key}: expected a boolean (true/false), got {text!r}")
    if isinstance(current, (int, float)) and not isinstance(current, bool):
        try:
            return kind(text)
        except ValueError:
            raise ConfigError(f"{key}: expected {'an integer' if kind is int else 'a number'}, got {text!r}") from None
    if isinstance(current, tuple):
        parts = [p for p in text.strip("()[] ").split(",") if p.strip()]
        try:
            return tuple(type(c)(p) for c, p in zip(current, parts, strict=True))
        except (ValueError, TypeError):
            raise ConfigError(f"{key}: expected {len(current)} comma-separated values, got {text!r}") from None
    return text


def _child(node: Any, key: str) -> Any:
    return node[key] if isinstance(node, dict) else getattr(node, key)


def lookup(cfg: Any, key: str) -> Any:
    """The value of a dotted field (`task.sim.num_envs`) of a nested config."""
    for part in key.split("."):
        cfg = _child(cfg, part)
    return cfg


def override(cfg: Any, key: str, value: Any) -> None:
    """Set a dotted field (`randomization.foot_friction`) of a nested dataclass config."""
    *path, last = key.split(".")
    node = cfg
    for i, part in enumerate(path + [last]):
        allowed = field_names(node)
        if part not in allowed:
            where = ".".join(path[:i]) or type(cfg).__name__
            raise ConfigError(f"unknown config key {key!r}: {where} has {', '.join(allowed) or 'no keys'}")
        if i < len(path):
            node = _child(node, part)
    current = _child(node, last)
    if dataclasses.is_dataclass(current) or isinstance(current, dict):
        raise ConfigError(f"config key {key!r} is a group: set one of {', '.join(field_names(current))}")
    if callable(current):
        if value == to_plain(current):  # a run's config.yaml names the function it already is
            return
        raise ConfigError(f"config key {key!r} is a function ({to_plain(current)}); set its weight or params instead")
    if isinstance(current, tuple) and isinstance(value, list):  # from YAML
        value = tuple(value)
    if isinstance(value, str) and not isinstance(current, str):
        value = parse_value(key, value, current)
    if isinstance(node, dict):
        node[last] = value
    elif value != current:
        try:
            setattr(node, last, value)
        except dataclasses.FrozenInstanceError:
            raise ConfigError(f"config key {key!r} is fixed (it is part of {type(node).__name__})") from None


def apply_overrides(cfg: Any, pairs: list[str] | dict[str, Any]) -> Any:
    """Apply `key=value` strings (or a dict), then re-run each dataclass's validation."""
    items = pairs.items() if isinstance(pairs, dict) else (split_pair(p) for p in pairs)
    for key, value in items:
        override(cfg, key, value)
    validate(cfg)
    return cfg


def split_pair(pair: str) -> tuple[str, str]:
    if "=" not in pair:
        raise ConfigError(f"override {pair!r} must be KEY=VALUE, a dotted config key and its value, e.g. sim.threads=2")
    key, value = pair.split("=", 1)
    return key.strip(), value.strip()


def validate(cfg: Any) -> None:
    """Run __post_init__ checks of a config tree after fields were changed."""
    for f in dataclasses.fields(cfg):
        child = getattr(cfg, f.name)
        if dataclasses.is_dataclass(child):
            validate(child)
    post = getattr(cfg, "__post_init__", None)
    if post is not None:
        post()


def to_plain(value: Any) -> Any:
    """A config as plain data for YAML: dataclasses as dicts, functions by their import path."""
    if dataclasses.is_dataclass(value):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if callable(value):
        return f"{value.__module__}:{value.__qualname__}"
    return value


def flatten(tree: dict, prefix: str = "") -> dict[str, Any]:
    """{"a": {"b": 1}} -> {"a.b": 1}: nested YAML as dotted overrides."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat |= flatten(value, name + ".")
        else:
            flat[name] = value
    return flat
