"""Strict configuration tables: a TOML table -> a frozen dataclass, or an error naming the key.

Every room declares its options as a frozen dataclass with defaults and builds
it with :func:`from_table`.  Unknown keys, wrong types and missing required
keys fail with the full dotted key, e.g. ``devices.imu.baud: expected int,
got str``.  Supported field types: ``bool``, ``int``, ``float`` (ints are
accepted), ``str``, ``tuple[float, ...]`` / ``tuple[int, ...]`` /
``tuple[str, ...]``, nested dataclasses (sub-tables), ``X | None``, unions
such as ``float | Literal["wmm"]`` (the first alternative that takes the value),
and ``Literal[...]`` of strings.

Whatever the type, a value that would break the program later is refused here,
named: floats must be finite (no ``nan``, ``inf``), integers fit TOML's 64 bits,
strings hold no NUL and at most :data:`MAX_STRING` characters.  A field can
narrow that with :func:`limited` (a range, a shorter length); ``__post_init__``
raises :class:`FieldError` to name one key of its own.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")

MAX_STRING = 4096  # characters: a path (Linux PATH_MAX), a device command
INT_LIMIT = 2**63  # TOML integers are 64-bit signed
LIMITS = "memsnav.limits"  # the field metadata key :func:`limited` sets


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names the key."""


class FieldError(ValueError):
    """Raised by a ``__post_init__`` about one of its fields: reported as ``where.key``."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key = key
        self.message = message


@dataclasses.dataclass(frozen=True, slots=True)
class Limits:
    low: float | None = None  # numbers (and each number of a tuple): low <= value <= high
    high: float | None = None
    max_length: int = MAX_STRING  # strings (and each string of a tuple), in characters


def limited(
    default: Any = dataclasses.MISSING,
    *,
    low: float | None = None,
    high: float | None = None,
    max_length: int = MAX_STRING,
) -> Any:
    """A dataclass field whose value :func:`from_table` keeps within these limits
    (no ``default``: a required key)."""
    return dataclasses.field(default=default, metadata={LIMITS: Limits(low, high, max_length)})


def from_table(cls: type[T], table: Mapping[str, Any] | None, where: str) -> T:
    """Build dataclass ``cls`` from ``table``; ``where`` is the table's dotted name."""
    table = {} if table is None else table
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table, got {type(table).__name__}")
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in table:
        if key not in known:
            raise ConfigError(
                f"{_join(where, key)}: unknown key (known: {', '.join(sorted(known))})"
            )
    values: dict[str, Any] = {}
    for name, f in known.items():
        key = _join(where, name)
        if name in table:
            values[name] = _convert(hints[name], table[name], key)
            _check_limits(f.metadata.get(LIMITS, DEFAULT_LIMITS), values[name], key)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{key}: required key is missing")
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        if isinstance(exc, FieldError):
            raise ConfigError(f"{_join(where, exc.key)}: {exc.message}") from None
        raise ConfigError(f"{where}: {exc}") from None


DEFAULT_LIMITS = Limits()


def _check_limits(limits: Limits, value: Any, key: str) -> None:
    if isinstance(value, tuple):
        for i, item in enumerate(value):
            _check_limits(limits, item, f"{key}[{i}]")
    elif isinstance(value, str):
        if len(value) > limits.max_length:
            raise ConfigError(f"{key}: {len(value)} characters, at most {limits.max_length}")
    elif isinstance(value, int | float) and not isinstance(value, bool):
        low, high = limits.low, limits.high
        if (low is not None and value < low) or (high is not None and value > high):
            raise ConfigError(f"{key}: {value!r} is out of range ({_range(low, high)})")


def _range(low: float | None, high: float | None) -> str:
    if high is None:
        return f">= {low:g}"
    if low is None:
        return f"<= {high:g}"
    return f"{low:g} to {high:g}"


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _convert(hint: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        errors = []
        for alternative in inner:  # the first alternative that takes the value
            try:
                return _convert(alternative, value, key)
            except ConfigError as exc:
                errors.append(str(exc).removeprefix(f"{key}: "))
        raise ConfigError(f"{key}: {' or '.join(errors)}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{key}: {_short(value)} is not one of {', '.join(map(repr, args))}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected an array, got {type(value).__name__}")
        item = args[0]
        return tuple(_convert(item, v, f"{key}[{i}]") for i, v in enumerate(value))
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return from_table(hint, value, key)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {_short(value)}")
        if not -INT_LIMIT <= value < INT_LIMIT:
            raise ConfigError(f"{key}: out of range (TOML integers are 64-bit)")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {_short(value)}")
        if isinstance(value, int) and not -INT_LIMIT <= value < INT_LIMIT:
            raise ConfigError(f"{key}: out of range (TOML integers are 64-bit)")
        if not math.isfinite(value):
            raise ConfigError(f"{key}: {value!r} is not a finite number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {_short(value)}")
        if "\0" in value:
            raise ConfigError(f"{key}: contains a NUL character")
        return value
    if hint is Any:
        return value
    raise TypeError(f"{key}: unsupported field type {hint}")


def _short(value: Any) -> str:
    """A value for an error line: a 70k-character string is not echoed whole."""
    if isinstance(value, int) and abs(value) >= INT_LIMIT:
        return "an integer beyond 64 bits"  # repr() of a 5000-digit int raises
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:40]}... ({len(text)} characters)"
