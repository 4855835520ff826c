"""Configuration of an HMR3300-class compass (the device's options table)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from drivers.hmr3300 import spec
from drivers.tables import ConfigError, from_table

WHERE = "hmr3300"


@dataclass(frozen=True, slots=True)
class Hmr3300Options:
    # heading-mode field order: datasheet/HMRlib H,P,R (default); the iLab driver reads H,R,P
    field_order: tuple[str, ...] = spec.FIELDS
    # what the encoder writes between fields (the datasheet example "123.4, 18.6, -0.5")
    separator: str = ", "

    def __post_init__(self) -> None:
        if sorted(self.field_order) != sorted(spec.FIELDS):
            raise ConfigError(
                f"{WHERE}.field_order: must order heading, pitch and roll, got {self.field_order}"
            )
        if self.separator.strip() != ",":
            raise ConfigError(f"{WHERE}.separator: must be a comma with optional spaces")


def load_options(options: Mapping[str, object] | Hmr3300Options | None) -> Hmr3300Options:
    if isinstance(options, Hmr3300Options):
        return options
    return from_table(Hmr3300Options, options, WHERE)
