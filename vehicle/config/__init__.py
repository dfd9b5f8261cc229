"""Typed, validated configuration: one schema mechanism for vehicle configs and scenarios."""

from vehicle.config.schema import ConfigError, example_yaml, load_file, load_mapping, param

__all__ = ["ConfigError", "example_yaml", "load_file", "load_mapping", "param"]
