"""Sensor errors the filter does not know: composite error processes for the simulator.

The filter's bias models are single processes (random constant, one Gauss-Markov,
one AR(p)).  A real MEMS sensor's error is a sum: white noise, bias instability
(flicker, 1/f), several time-correlated terms of different correlation times, a rate
random walk, a warm-up drift, quantisation.  A *truth preset* names such a sum per
axis; the simulator draws the IMU's errors from it (``simulate_drive(truth=...)``,
:meth:`AxisTruth.errors`) and the experiment (:mod:`replay.experiment`) fits the
filter's models to static records drawn from it, so the filter is never handed the
truth's parameters.

Each term states its units and where its number comes from:

* ``[paper T1]`` Park & Gao (2008) Table 1 (RGA300CA datasheet limits: VRW < 0.15
  m/s/sqrt(h), ARW < 2.25 deg/sqrt(h), resolution < 1 mg and < 0.025 deg/s);
* ``[paper T2]``, ``[paper T3]`` Tables 2 and 3 (zero-offset bias, its run-to-run
  st.d. and the scale factor, as in ``fusion/models/rga300ca-paper.toml``);
* ``[paper F10-13]`` Figures 10-13 and section 5: short correlation times, time-
  correlated accelerometer error, a yaw gyro that is "quite purely random", the
  residual variance levelling off near order 4 for the accelerometers, and a 3 h
  warm-up whose temperature drift was cut before modelling;
* ``[chosen]`` memsnav's choice where the paper gives no number (the amplitudes of
  flicker, of the correlated terms, of the rate random walk and of the warm-up).

Conventions (IEEE 952 / 1293, rate data): white noise density ``N`` in unit*sqrt(s)
(per-sample sigma ``N / sqrt(dt)``); bias instability ``B`` with IEEE's two-sided
flicker PSD ``B^2 / (2 pi f)`` (one-sided ``B^2 / (pi f)``), whose Allan deviation
floor is ``sqrt(2 ln 2 / pi) B = 0.664 B``; rate random
walk ``K`` in unit/sqrt(s) (``ADEV = K sqrt(tau / 3)``); Gauss-Markov ``sigma`` the
stationary st.d. and ``tau_s`` the correlation time; the warm-up an exponential
``A exp(-t / tau)`` with ``A ~ N(0, sigma^2)`` drawn per run, ``t`` from power-on.
Quantisation is the wire LSB the simulator applies to every sample
(:class:`replay.sim.sensors.ImuQuantisation`: 0.09 mg, 0.0046 deg/s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from replay.sim.sensors import gauss_markov

FloatArray = npt.NDArray[np.float64]

MG = 9.80665e-3  # m/s^2 per mg
DEG = math.pi / 180.0


@dataclass(frozen=True, slots=True)
class White:
    density: float  # N, unit*sqrt(s)
    source: str


@dataclass(frozen=True, slots=True)
class Flicker:
    bias_instability: float  # B, unit (Allan floor 0.664 B)
    source: str


@dataclass(frozen=True, slots=True)
class GaussMarkov:
    sigma: float  # stationary st.d., unit
    tau_s: float  # correlation time
    source: str


@dataclass(frozen=True, slots=True)
class RateRandomWalk:
    k: float  # K, unit/sqrt(s)
    source: str


@dataclass(frozen=True, slots=True)
class WarmUp:
    sigma: float  # st.d. of the drift's amplitude at power-on, unit
    tau_s: float  # its time constant
    source: str


Term = White | Flicker | GaussMarkov | RateRandomWalk | WarmUp


@dataclass(frozen=True, slots=True)
class AxisTruth:
    """One axis: the deterministic part (as the lab calibration measures it) and the sum
    of random terms."""

    unit: str
    bias: float  # zero-offset bias, mean over units
    bias_sigma: float  # run-to-run (turn-on) st.d.
    scale_factor: float
    terms: tuple[Term, ...]

    def errors(
        self, n: int, rate_hz: float, rng: np.random.Generator, start_s: float = 0.0
    ) -> FloatArray:
        """The random part of one axis: ``n`` samples at ``rate_hz``, ``start_s`` after power-on
        (the warm-up has decayed by then; the other terms are stationary)."""
        dt = 1.0 / rate_hz
        out = np.zeros(n)
        for term in self.terms:  # a fixed order: deterministic per seed
            if isinstance(term, White):
                out += rng.normal(0.0, term.density / math.sqrt(dt), n)
            elif isinstance(term, Flicker):
                out += flicker(n, rate_hz, term.bias_instability, rng)
            elif isinstance(term, GaussMarkov):
                out += gauss_markov(n, term.sigma, math.exp(-dt / term.tau_s), rng)
            elif isinstance(term, RateRandomWalk):
                out += np.cumsum(rng.normal(0.0, term.k * math.sqrt(dt), n))
            elif isinstance(term, WarmUp):
                amplitude = rng.normal(0.0, term.sigma)
                t = start_s + np.arange(n) * dt
                out += amplitude * np.exp(-t / term.tau_s)
        return out


@dataclass(frozen=True, slots=True)
class TruthPreset:
    name: str
    description: str
    axes: Mapping[str, AxisTruth]


def flicker(
    n: int, rate_hz: float, bias_instability: float, rng: np.random.Generator
) -> FloatArray:
    """1/f noise with the one-sided PSD ``B^2 / (pi f)``, shaped in the frequency domain.

    For a DFT ``X_m`` of ``n`` samples at ``fs`` the one-sided PSD is ``2 |X_m|^2 / (n fs)``,
    so each bin gets a complex Gaussian of ``E|X_m|^2 = S(f_m) n fs / 2``.  The mean (f = 0)
    is left out: the turn-on bias is drawn separately.
    """
    if n < 2 or bias_instability == 0.0:
        return np.zeros(n)
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    psd = np.zeros_like(f)
    psd[1:] = bias_instability**2 / (math.pi * f[1:])
    scale = np.sqrt(psd * n * rate_hz / 2.0)
    spectrum = scale * (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) / math.sqrt(2.0)
    spectrum[0] = 0.0
    if n % 2 == 0:
        spectrum[-1] = spectrum[-1].real * math.sqrt(2.0)  # the Nyquist bin is real
    out: FloatArray = np.fft.irfft(spectrum, n)
    return out


# --- the presets ------------------------------------------------------------------------

# the deterministic part of each axis, as fusion/models/rga300ca-paper.toml has it
_ACCEL_X = {"bias": 2.3961 * MG, "bias_sigma": 0.8858 * MG, "scale_factor": -0.00093}
_ACCEL_Y = {"bias": 2.4233 * MG, "bias_sigma": 1.1304 * MG, "scale_factor": -0.001284}
_ACCEL_Z = {"bias": 2.0901 * MG, "bias_sigma": 0.8356 * MG, "scale_factor": -0.000962}
_GYRO_Z = {"bias": 0.2813 * DEG, "bias_sigma": 0.0407 * DEG, "scale_factor": -0.003984}

VRW = White(0.15 / 60.0, "[paper T1] VRW < 0.15 m/s/sqrt(h), the limit taken as the value")
ARW = White(2.25 / 60.0 * DEG, "[paper T1] ARW < 2.25 deg/sqrt(h), the limit taken as the value")


def _accel(deterministic: Mapping[str, float], *terms: Term) -> AxisTruth:
    return AxisTruth("m/s^2", terms=(VRW, *terms), **deterministic)


def _gyro(*terms: Term) -> AxisTruth:
    return AxisTruth("rad/s", terms=(ARW, *terms), **_GYRO_Z)


def _pure_gm() -> TruthPreset:
    gm = GaussMarkov(0.5 * MG, 60.0, "[chosen] 0.5 mg, 60 s (the shipped GM model's values)")
    gyro_gm = GaussMarkov(0.01 * DEG, 300.0, "[chosen] 0.01 deg/s, 300 s")
    return TruthPreset(
        "pure-gm",
        "white noise plus one first-order Gauss-Markov per axis: the filter's own GM "
        "family, where an AR model has nothing more to find",
        {
            "accel_x": _accel(_ACCEL_X, gm),
            "accel_y": _accel(_ACCEL_Y, gm),
            "accel_z": _accel(_ACCEL_Z),
            "gyro_z": _gyro(gyro_gm),
        },
    )


def _composite(scale: float, name: str, description: str) -> TruthPreset:
    """White + flicker + three GM terms + RRW + warm-up; ``scale`` multiplies the
    correlated amplitudes (the accelerometers' only)."""
    accel_terms: tuple[Term, ...] = (
        Flicker(0.3 * MG * scale, "[chosen] B = 0.3 mg (Allan floor 0.2 mg)"),
        GaussMarkov(0.4 * MG * scale, 1.5, "[paper F10] short correlation: 0.4 mg, 1.5 s"),
        GaussMarkov(0.5 * MG * scale, 20.0, "[chosen] 0.5 mg, 20 s"),
        GaussMarkov(0.6 * MG * scale, 400.0, "[chosen] thermal: 0.6 mg, 400 s"),
        RateRandomWalk(2e-6 * scale, "[chosen] K = 2e-6 m/s^2/sqrt(s)"),
        WarmUp(
            3.0 * MG, 2700.0, "[paper F10-13] 3 h warm-up cut by the paper; [chosen] 3 mg, 45 min"
        ),
    )
    gyro_terms: tuple[Term, ...] = (
        Flicker(0.003 * DEG, "[chosen] B = 0.003 deg/s (11 deg/h)"),
        GaussMarkov(0.004 * DEG, 120.0, "[chosen] 0.004 deg/s, 120 s"),
        RateRandomWalk(2e-6 * DEG, "[chosen] K = 2e-6 deg/s/sqrt(s)"),
        WarmUp(0.05 * DEG, 2700.0, "[chosen] 0.05 deg/s, 45 min"),
    )
    return TruthPreset(
        name,
        description,
        {
            "accel_x": _accel(_ACCEL_X, *accel_terms),
            "accel_y": _accel(_ACCEL_Y, *accel_terms),
            "accel_z": _accel(_ACCEL_Z, accel_terms[0], accel_terms[-1]),
            "gyro_z": _gyro(*gyro_terms),
        },
    )


PRESETS: dict[str, TruthPreset] = {
    p.name: p
    for p in (
        _pure_gm(),
        _composite(
            1.0,
            "composite",
            "white + bias instability (flicker) + Gauss-Markov terms of 1.5, 20 and 400 s "
            "+ rate random walk + warm-up, at lab-level amplitudes",
        ),
        _composite(
            4.0,
            "composite-strong",
            "the composite with 4x the correlated accelerometer amplitudes (a unit of the "
            "same type at the datasheet's worse end)",
        ),
    )
}
DEFAULT_PRESET = "composite"


def preset(name: str) -> TruthPreset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown truth preset {name!r}; known: {', '.join(PRESETS)}") from None
