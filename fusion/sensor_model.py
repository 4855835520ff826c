"""The sensor-model file: per-axis error models that calibration writes and fusion reads.

Format (TOML), one table per sensor axis, keys with their units::

    [meta]
    source = "memsnav model static.mcap"     # free text: how it was made
    sensor = "RGA300CA"

    [axes.accel_x]                 # sensor axes: accel_x/y/z, gyro_x/y/z
    unit = "m/s^2"                 # "m/s^2" for accelerometers, "rad/s" for gyros
    bias = 0.0                     # nominal zero-offset bias (unit), subtracted before use
    bias_sigma = 0.03              # 1-sigma of the turn-on bias (unit): random-constant part
    scale_factor = 0.0             # first-order scale factor error, dimensionless (0.01 = 1 %)
    noise_density = 0.0012         # white noise, unit*sqrt(s) (= unit/sqrt(Hz)); VRW/ARW
    kind = "gauss-markov"          # "random-constant" | "gauss-markov" | "ar" | "white"
    gm_sigma = 0.005               # GM: steady-state 1-sigma (unit)
    gm_beta_per_s = 0.1            # GM: 1 / correlation time (1/s)
    ar_coefficients = [a1, a2, a3, a4]  # AR: paper's sign, X_t + a1 X_{t-1} + ... = e_t
    ar_noise_variance = 1e-6       # AR: variance of e_t (unit^2), per AR step
    ar_rate_hz = 20.0              # AR: the rate the AR model steps at

Keys that do not apply to an axis's ``kind`` may be left out.  Unknown keys
are errors, named with their table.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

AXES = ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")
KINDS = ("random-constant", "gauss-markov", "ar", "white")


class SensorModelError(ValueError):
    """A sensor-model file that cannot be used, with the offending key named."""


@dataclass(frozen=True, slots=True)
class AxisModel:
    unit: str
    kind: str = "random-constant"
    bias: float = 0.0
    bias_sigma: float = 0.0
    scale_factor: float = 0.0
    noise_density: float = 0.0
    gm_sigma: float | None = None
    gm_beta_per_s: float | None = None
    ar_coefficients: tuple[float, ...] = ()
    ar_noise_variance: float | None = None
    ar_rate_hz: float | None = None

    def check(self, where: str) -> None:
        if self.kind not in KINDS:
            raise SensorModelError(f"{where}.kind: {self.kind!r} is not one of {KINDS}")
        if self.unit not in ("m/s^2", "rad/s"):
            raise SensorModelError(f"{where}.unit: {self.unit!r} is not 'm/s^2' or 'rad/s'")
        for name in ("bias_sigma", "noise_density"):
            if getattr(self, name) < 0:
                raise SensorModelError(f"{where}.{name}: must be >= 0")
        if self.kind == "gauss-markov":
            if self.gm_sigma is None or self.gm_beta_per_s is None:
                raise SensorModelError(f"{where}: gauss-markov needs gm_sigma and gm_beta_per_s")
            if self.gm_sigma < 0 or self.gm_beta_per_s <= 0:
                raise SensorModelError(f"{where}: gm_sigma must be >= 0 and gm_beta_per_s > 0")
        if self.kind == "ar":
            if not self.ar_coefficients or self.ar_noise_variance is None or not self.ar_rate_hz:
                raise SensorModelError(
                    f"{where}: kind ar needs ar_coefficients, ar_noise_variance and ar_rate_hz"
                )
            if self.ar_noise_variance < 0 or self.ar_rate_hz <= 0:
                raise SensorModelError(f"{where}: ar_noise_variance >= 0 and ar_rate_hz > 0")


@dataclass(frozen=True, slots=True)
class SensorModel:
    axes: dict[str, AxisModel]
    meta: dict[str, str] = field(default_factory=dict)

    def axis(self, name: str) -> AxisModel:
        try:
            return self.axes[name]
        except KeyError:
            raise SensorModelError(f"sensor model has no axis {name!r}") from None


_AXIS_KEYS = {f.name for f in fields(AxisModel)}


def from_dict(data: dict[str, Any], where: str = "sensor model") -> SensorModel:
    unknown = set(data) - {"meta", "axes"}
    if unknown:
        raise SensorModelError(f"{where}: unknown key {sorted(unknown)[0]!r}")
    meta = {str(k): str(v) for k, v in data.get("meta", {}).items()}
    axes: dict[str, AxisModel] = {}
    for name, table in data.get("axes", {}).items():
        at = f"axes.{name}"
        if name not in AXES:
            raise SensorModelError(f"{where}: unknown axis {at!r} (axes are {', '.join(AXES)})")
        if not isinstance(table, dict):
            raise SensorModelError(f"{where}: {at} must be a table")
        bad = set(table) - _AXIS_KEYS
        if bad:
            raise SensorModelError(f"{where}: unknown key '{at}.{sorted(bad)[0]}'")
        if "unit" not in table:
            raise SensorModelError(f"{where}: {at}.unit is required")
        values = dict(table)
        if "ar_coefficients" in values:
            values["ar_coefficients"] = tuple(float(a) for a in values["ar_coefficients"])
        for key, value in values.items():
            if key in ("unit", "kind", "ar_coefficients"):
                continue
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise SensorModelError(f"{where}: {at}.{key} must be a number")
            if not math.isfinite(value):
                raise SensorModelError(f"{where}: {at}.{key} must be finite")
        model = AxisModel(**values)
        model.check(f"{where}: {at}")
        axes[name] = model
    return SensorModel(axes=axes, meta=meta)


def loads(text: str, where: str = "sensor model") -> SensorModel:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SensorModelError(f"{where}: {exc}") from None
    return from_dict(data, where)


def load(path: str | Path) -> SensorModel:
    path = Path(path)
    return loads(path.read_text(encoding="utf-8"), str(path))


def _toml_value(value: object) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def dumps(model: SensorModel) -> str:
    """TOML text that :func:`loads` reads back to an equal model (floats exact)."""
    lines = ["# memsnav sensor model (see fusion/sensor_model.py for keys and units)", "[meta]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in model.meta.items()]
    for name, axis in model.axes.items():
        lines += ["", f"[axes.{name}]"]
        for f in fields(AxisModel):
            value = getattr(axis, f.name)
            if value is None or value == ():
                continue
            lines.append(f"{f.name} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"
