from dataclasses import dataclass, field
from typing import Literal

import pytest

from drivers.tables import ConfigError, FieldError, from_table, limited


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


@dataclass(frozen=True)
class Limited:
    rate_hz: float = limited(1.0, low=0.0, high=100.0)
    count: int = limited(3, low=1, high=10)
    name: str = limited("x", max_length=8)
    names: tuple[str, ...] = limited((), max_length=4)
    free: float = 0.0
    text: str = ""

    def __post_init__(self) -> None:
        if self.name == "bad":
            raise FieldError("name", "is bad")


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"free": float("nan")}, "t.free: nan is not a finite number"),
        ({"free": float("-inf")}, "t.free: -inf is not a finite number"),
        ({"free": 10**400}, r"t.free: out of range \(TOML integers are 64-bit\)"),
        ({"count": 2**63}, r"t.count: out of range \(TOML integers are 64-bit\)"),
        ({"rate_hz": 100.5}, r"t.rate_hz: 100.5 is out of range \(0 to 100\)"),
        ({"count": 0}, r"t.count: 0 is out of range \(1 to 10\)"),
        ({"name": "n" * 9}, "t.name: 9 characters, at most 8"),
        ({"names": ["ok", "toolong"]}, r"t.names\[1\]: 7 characters, at most 4"),
        ({"text": "a\0b"}, "t.text: contains a NUL character"),
        ({"text": "t" * 5000}, "t.text: 5000 characters, at most 4096"),
        ({"name": "bad"}, "t.name: is bad"),  # a FieldError from __post_init__, named
        ({"text": 10**5000}, "t.text: expected a string, got an integer beyond 64 bits"),
    ],
)
def test_limits_name_the_key(table: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        from_table(Limited, table, "t")


def test_values_within_their_limits_pass() -> None:
    cfg = from_table(Limited, {"rate_hz": 0, "count": 10, "names": ["abcd"], "free": -1e300}, "t")
    assert cfg == Limited(rate_hz=0.0, count=10, names=("abcd",), free=-1e300)
