"""Set one value deep in a scenario by its dotted key (``comms.loss``,
``vehicle.control.law``), validated by the same schema as the files: ``cotrack sim --set``
and ``cotrack study --vary`` use it. A bad key or value is a ``ConfigError`` naming it."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

import yaml

from vehicle.config.schema import ConfigError, _convert


def parse_value(text: str) -> Any:
    """A command-line value as YAML would read it (``0.3``, ``rhc``, ``"6 deg/s"``, ``[1, 2]``)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def override(obj: Any, key: str, value: Any, source: str = "--set", _prefix: str = "") -> Any:
    """``obj`` (a frozen dataclass) with the field at dotted ``key`` set to ``value``."""
    head, _, rest = key.partition(".")
    full = f"{_prefix}{head}"
    if not dataclasses.is_dataclass(obj):
        raise ConfigError(source, full, "a key of a section", key)
    fields = {f.name: f for f in dataclasses.fields(obj)}
    if head not in fields:
        raise ConfigError(source, full, f"one of the keys {sorted(fields)}", head)
    current = getattr(obj, head)
    if rest:
        new = override(current, rest, value, source, f"{full}.")
    else:
        hint = typing.get_type_hints(type(obj))[head]
        new = _convert(hint, value, fields[head].metadata, source, full)
    out = dataclasses.replace(obj, **{head: new})  # type: ignore[type-var]
    check = getattr(out, "validate", None)
    problem = check() if check is not None else None
    if problem:
        k, expected, found = problem
        raise ConfigError(source, f"{_prefix}{k}", expected, found)
    return out


def apply_all(obj: Any, pairs: list[tuple[str, Any]], source: str = "--set") -> Any:
    for key, value in pairs:
        obj = override(obj, key, value, source)
    return obj


def parse_pair(text: str, source: str = "--set") -> tuple[str, Any]:
    """``KEY=VALUE`` -> (key, parsed value)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(source, text, "KEY=VALUE", text)
    return key.strip(), parse_value(raw.strip())
