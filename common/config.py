"""Typed, loud configuration: TOML decoded into frozen msgspec Structs.

A bad value fails at start with the file, the field path and the allowed
range, as msgspec words it (for example
``Expected `float` >= 0.01 - at `$.wheelbase_m```). Nothing is clamped.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import TypeVar

import msgspec

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message names the field."""


def decode_mapping(data: dict, type_: type[T], source: str = "<config>") -> T:
    try:
        return msgspec.convert(data, type_, strict=True)
    except msgspec.ValidationError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_toml(path: str | Path, type_: type[T]) -> T:
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return decode_mapping(raw, type_, str(path))


def named_files(directory: Path) -> list[str]:
    """The names (stems) of the TOML files in a directory of named configurations."""
    return sorted(p.stem for p in Path(directory).glob("*.toml"))


def resolve_named(name_or_path: str | Path, directory: Path, what: str) -> Path:
    """`name` -> directory/name.toml (it must exist); a path ending in .toml is taken as is."""
    p = Path(name_or_path)
    if p.suffix == ".toml":
        return p
    p = Path(directory) / f"{name_or_path}.toml"
    if not p.exists():
        raise ConfigError(f"{what} {str(name_or_path)!r} not found; known: {', '.join(named_files(directory))}")
    return p
