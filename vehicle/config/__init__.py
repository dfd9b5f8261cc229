"""Typed, validated configuration: one schema mechanism for vehicle configs and scenarios."""

from typing import Any

_SCHEMA = ("ConfigError", "example_yaml", "load_file", "load_mapping", "param")


def __getattr__(name: str) -> Any:
    """``vehicle.config.X`` for the schema's names, imported on first use: a module that needs only
    ``vehicle.config.errors`` (``cotrack --help``) does not load yaml and the schema."""
    if name in _SCHEMA:
        from vehicle.config import schema

        return getattr(schema, name)
    raise AttributeError(f"module 'vehicle.config' has no attribute {name!r}")


__all__ = ["ConfigError", "example_yaml", "load_file", "load_mapping", "param"]
