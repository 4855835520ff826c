"""Checking and conditioning a static record before it is modelled.

The paper (section 5) uses only the stable part of a record after the
warm-up, removes its trend, and models what is left.  This module does that
and refuses, or warns about, input that would give a silently wrong fit:

* too short, NaN/inf, constant -> :class:`ModelInputError`;
* a trend large against the noise, or values implausible for the stated
  unit (a static gyro reading 30 "rad/s" is in deg/s) -> a warning string in
  :attr:`Prepared.warnings` (the CLI prints them on stderr);
* averaging to the bias time scale: block means of ``factor`` samples, so an
  AR/GM model describes the bias rather than engine vibration.  The output
  rate is ``rate / factor`` and the boxcar's -3 dB band edge is
  ``0.443 * rate / factor`` (stated in every result).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

MIN_SAMPLES = 200  # below this nothing here gives a usable estimate
STANDARD_GRAVITY = 9.80665
TREND_WARN_FRACTION = 0.5  # warn when the trend spans more than half a noise sigma
BOXCAR_3DB = 0.443  # -3 dB frequency of an M-sample moving mean, times rate/M

# input unit -> (SI unit, factor to SI)
UNITS: dict[str, tuple[str, float]] = {
    "m/s^2": ("m/s^2", 1.0),
    "g": ("m/s^2", STANDARD_GRAVITY),
    "mg": ("m/s^2", STANDARD_GRAVITY / 1000.0),
    "rad/s": ("rad/s", 1.0),
    "deg/s": ("rad/s", math.pi / 180.0),
    "deg/h": ("rad/s", math.pi / 180.0 / 3600.0),
}
UNIT_MATCH = 1.2  # a unit explains a gain when its factor is within 20 % of it


class ModelInputError(ValueError):
    """A record that cannot be modelled; the message says why."""


@dataclass(frozen=True, slots=True)
class Prepared:
    values: FloatArray  # the conditioned series (warm-up cut, averaged, detrended)
    rate_hz: float  # its sample rate
    input_rate_hz: float
    averaging: int  # block-mean factor applied (1 = none)
    band_hz: float  # -3 dB band edge of the averaging (rate/2 when none)
    warmup_s: float
    trend_per_hour: float  # removed linear trend (unit/h); 0.0 when not removed
    mean: float  # of the averaged series, before detrending (unit)
    warnings: tuple[str, ...] = field(default=())


def check_series(x: FloatArray, name: str = "series", min_samples: int = MIN_SAMPLES) -> None:
    """Raise :class:`ModelInputError` on input no model can be fitted to."""
    if x.ndim != 1:
        raise ModelInputError(f"{name}: expected a 1-D series, got shape {x.shape}")
    bad = int(np.count_nonzero(~np.isfinite(x)))
    if bad:
        raise ModelInputError(
            f"{name}: {bad} of {x.size} samples are NaN or infinite; "
            "cut the record to a clean stretch (gaps break the time correlation)"
        )
    if x.size < min_samples:
        raise ModelInputError(f"{name}: {x.size} samples is too short (need >= {min_samples})")
    spread = float(np.ptp(x))
    if spread == 0.0 or spread <= 1e-12 * max(1.0, float(np.abs(x).max())):
        raise ModelInputError(
            f"{name}: the signal is constant ({float(x[0]):.6g}); a stuck sensor or a wrong column"
        )


def unit_warnings(x: FloatArray, unit: str, name: str) -> list[str]:
    """Static values implausible for ``unit`` (SI), e.g. deg/s or g mistaken for SI.

    Heuristics for a *static* record, so warnings, not errors: a MEMS gyro's bias
    is a few deg/s at most (RGA300CA: < 2 deg/s = 0.035 rad/s) and its noise a
    few 0.01 deg/s; an accelerometer axis reads within +-g at rest, with noise of
    the order of 1 mg (0.01 m/s^2).
    """
    out: list[str] = []
    mean = float(np.mean(x))
    std = float(np.std(x))
    if unit == "rad/s":
        if abs(mean) > 0.1 or std > 0.05:
            out.append(
                f"{name}: static rate mean {mean:.3g}, std {std:.3g} rad/s is implausible "
                f"for a MEMS gyro at rest ({math.degrees(mean):.3g} deg/s): is the record "
                "in deg/s?  Use --unit deg/s"
            )
    elif unit == "m/s^2":
        if abs(mean) > 3.0 * STANDARD_GRAVITY:
            out.append(
                f"{name}: static specific force {mean:.4g} m/s^2 exceeds 3 g: "
                "is the record in mg or cm/s^2?  Use --unit mg"
            )
        elif 0.0 < std < 2e-3 and 0.7 < abs(mean) < 1.3:
            out.append(
                f"{name}: mean {mean:.4g} with noise {std:.2g} looks like g, not m/s^2; "
                "use --unit g"
            )
    return out


def unit_for_gain(gain: float, si: str, given: str | None = None) -> str | None:
    """The input unit that explains values reading ``gain`` times the truth, or None.

    Values loaded with the factor of ``given`` (SI when None) that come out
    ``gain`` times too large were really in the unit whose factor to SI is
    factor(given) / gain: a record in g read as m/s^2 has a gain of 1/9.8.
    Used by ``model`` (static triad magnitude against g) and ``calibrate``
    (fitted 1 + scale factor), so both name the same ``--unit``.
    """
    if not (math.isfinite(gain) and gain != 0.0):
        return None
    target = (UNITS[given][1] if given else 1.0) / abs(gain)
    for unit, (unit_si, factor) in UNITS.items():
        if unit_si == si and 1.0 / UNIT_MATCH < factor / target < UNIT_MATCH:
            return unit
    return None


def triad_unit_warning(means: dict[str, float], given: str | None = None) -> str | None:
    """The magnitude of the three static accelerometer means says the unit: ~9.8 m/s^2."""
    if not all(a in means for a in ("accel_x", "accel_y", "accel_z")):
        return None
    norm = math.sqrt(sum(means[a] ** 2 for a in ("accel_x", "accel_y", "accel_z")))
    if 8.0 < norm < 11.5:
        return None
    hint = unit_for_gain(norm / STANDARD_GRAVITY, "m/s^2", given)
    return (
        f"accelerometer: the static specific force magnitude is {norm:.4g}, not about "
        f"9.8 m/s^2: "
        + (
            f"the record looks like {hint}; use --unit {hint}"
            if hint
            else "wrong units, or the unit was moving"
        )
    )


def block_mean(x: FloatArray, factor: int) -> FloatArray:
    """Means of consecutive blocks of ``factor`` samples (the tail is dropped)."""
    if factor <= 1:
        return x
    n = x.size // factor
    return np.asarray(x[: n * factor].reshape(n, factor).mean(axis=1), dtype=np.float64)


def averaging_factor(rate_hz: float, target_hz: float | None) -> int:
    if target_hz is None or target_hz >= rate_hz:
        return 1
    if target_hz <= 0:
        raise ModelInputError(f"averaging rate must be > 0 Hz, got {target_hz}")
    return max(1, round(rate_hz / target_hz))


def linear_trend(x: FloatArray, rate_hz: float) -> tuple[float, float]:
    """(slope per second, intercept) of the least-squares line through x."""
    t = np.arange(x.size, dtype=np.float64) / rate_hz
    t -= t.mean()
    slope = float(np.einsum("i,i->", t, x - x.mean())) / float(np.einsum("i,i->", t, t))
    return slope, float(x.mean())


def prepare(
    x: FloatArray,
    rate_hz: float,
    name: str = "series",
    unit: str = "",
    *,
    warmup_s: float = 0.0,
    average_to_hz: float | None = None,
    detrend: bool = True,
    min_samples: int = MIN_SAMPLES,
) -> Prepared:
    """Cut the warm-up, average to the bias time scale, remove the trend."""
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ModelInputError(f"{name}: sample rate must be a positive number, got {rate_hz}")
    data = np.asarray(x, dtype=np.float64)
    check_series(data, name, min_samples)
    warnings = unit_warnings(data, unit, name)
    if not (warmup_s >= 0 and math.isfinite(warmup_s)):
        raise ModelInputError(f"{name}: warm-up must be >= 0 s, got {warmup_s}")
    skip = round(warmup_s * rate_hz)
    if skip >= data.size:
        raise ModelInputError(
            f"{name}: warm-up of {warmup_s:g} s is longer than the record "
            f"({data.size} samples, {data.size / rate_hz:.6g} s)"
        )
    if data.size - skip < min_samples:
        raise ModelInputError(
            f"{name}: warm-up of {warmup_s:g} s leaves {data.size - skip} samples "
            f"(need >= {min_samples})"
        )
    data = data[skip:]
    factor = averaging_factor(rate_hz, average_to_hz)
    data = block_mean(data, factor)
    rate = rate_hz / factor
    if data.size < min_samples:
        raise ModelInputError(
            f"{name}: averaging to {rate:g} Hz leaves {data.size} samples (need >= {min_samples})"
        )
    band = BOXCAR_3DB * rate if factor > 1 else rate / 2.0
    slope, mean = linear_trend(data, rate)
    duration_s = data.size / rate
    residual = data - mean - slope * (np.arange(data.size) / rate - (duration_s - 1 / rate) / 2)
    noise = float(np.std(residual))
    span = abs(slope) * duration_s
    if noise > 0 and span > TREND_WARN_FRACTION * noise:
        what = "removed" if detrend else "NOT removed (--no-detrend)"
        warnings.append(
            f"{name}: non-stationary, a linear trend of {slope * 3600:.4g} {unit}/h "
            f"({span / noise:.2f} noise sigma over the record) was {what}; "
            "temperature drift? cut more warm-up"
        )
    values = residual if detrend else data - mean
    return Prepared(
        values=np.asarray(values, dtype=np.float64),
        rate_hz=rate,
        input_rate_hz=rate_hz,
        averaging=factor,
        band_hz=band,
        warmup_s=skip / rate_hz,
        trend_per_hour=slope * 3600.0 if detrend else 0.0,
        mean=mean,
        warnings=tuple(warnings),
    )
