from dataclasses import dataclass, field
from typing import Literal

import pytest

from drivers.tables import ConfigError, from_table


@dataclass(frozen=True)
class Inner:
    rate_hz: float = 1.0


@dataclass(frozen=True)
class Outer:
    port: str
    baud: int = 38400
    mode: Literal["polled", "continuous"] = "continuous"
    gains: tuple[float, ...] = ()
    latency_s: float | None = None
    inner: Inner = field(default_factory=Inner)


def test_builds_nested_dataclass() -> None:
    cfg = from_table(Outer, {"port": "/dev/x", "gains": [1, 2.5], "inner": {"rate_hz": 5}}, "imu")
    assert cfg == Outer(port="/dev/x", gains=(1.0, 2.5), inner=Inner(rate_hz=5.0))


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"port": "x", "bogus": 1}, "imu.bogus: unknown key"),
        ({}, "imu.port: required key is missing"),
        ({"port": "x", "baud": "fast"}, "imu.baud: expected an integer"),
        ({"port": "x", "baud": True}, "imu.baud: expected an integer"),
        ({"port": "x", "mode": "burst"}, "imu.mode: 'burst' is not one of"),
        ({"port": "x", "inner": {"rate": 1}}, "imu.inner.rate: unknown key"),
        ({"port": "x", "gains": [1, "a"]}, r"imu.gains\[1\]: expected a number"),
    ],
)
def test_errors_name_the_key(table: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        from_table(Outer, table, "imu")


@dataclass(frozen=True)
class WithUnion:
    declination_deg: float | Literal["wmm"] = 0.0


def test_union_takes_the_first_alternative_that_fits() -> None:
    assert from_table(WithUnion, {"declination_deg": 3}, "f").declination_deg == 3.0
    assert from_table(WithUnion, {"declination_deg": "wmm"}, "f").declination_deg == "wmm"
    with pytest.raises(ConfigError, match=r"f.declination_deg: expected a number.* or 'x' is"):
        from_table(WithUnion, {"declination_deg": "x"}, "f")
