"""Named model sets: which bias model per axis and which aids are on by default.

=========  =====================  ============  =================================================
name       accelerometer x/y      yaw gyro      aids (defaults; each can be switched in [filter])
=========  =====================  ============  =================================================
paper-rc   random constant        random const  GPS position (eq. 13-15, 8 states)
paper-gm   1st-order GM           white         GPS position (8 states)
paper-ar   AR(p) (p=4: 14 states) white         GPS position (eq. 16-17)
full       axis ``kind`` (AR/GM)  GM or RC      GPS position + velocity, compass, NHC, ZUPT/ZARU,
                                                roll/pitch tracking with x/y gyros (3-axis IMUs),
                                                GPS/compass error states (where configured)
=========  =====================  ============  =================================================
"""

from __future__ import annotations

from dataclasses import dataclass

from fusion.blocks import AutoRegressive, Block, GaussMarkov, RandomConstant, White
from fusion.config import FilterConfig
from fusion.sensor_model import AxisModel, SensorModelError


@dataclass(frozen=True)
class Aids:
    gps_position: bool
    gps_velocity: bool
    compass: bool
    nhc: bool
    zupt: bool
    zaru: bool
    tilt: bool
    error_states: bool  # the GPS / compass error states, where their values are configured


_DEFAULT_AIDS = {
    "paper-rc": (False, False, False, False, False, False, False),
    "paper-gm": (False, False, False, False, False, False, False),
    "paper-ar": (False, False, False, False, False, False, False),
    "full": (True, True, True, True, True, True, True),
}


def aids(config: FilterConfig) -> Aids:
    vel, compass, nhc, zupt, zaru, tilt, error_states = _DEFAULT_AIDS[config.model_set]

    def pick(value: bool | None, default: bool) -> bool:
        return default if value is None else value

    return Aids(
        gps_position=config.gps_position,
        gps_velocity=pick(config.gps_velocity, vel),
        compass=pick(config.compass, compass),
        nhc=pick(config.nhc, nhc),
        zupt=pick(config.zupt, zupt),
        zaru=pick(config.zaru, zaru),
        tilt=pick(config.tilt, tilt),
        error_states=pick(config.error_states, error_states),
    )


def _gm(axis: AxisModel, name: str) -> GaussMarkov:
    if axis.gm_sigma is None or axis.gm_beta_per_s is None:
        raise SensorModelError(f"{name}: the model set needs gm_sigma and gm_beta_per_s")
    return GaussMarkov(axis.gm_sigma, axis.gm_beta_per_s)


def _ar(axis: AxisModel, name: str) -> AutoRegressive:
    if not axis.ar_coefficients or axis.ar_noise_variance is None or not axis.ar_rate_hz:
        raise SensorModelError(f"{name}: the model set needs ar_coefficients/_noise_variance/_rate")
    return AutoRegressive(axis.ar_coefficients, axis.ar_noise_variance, axis.ar_rate_hz)


def accel_block(model_set: str, axis: AxisModel, name: str) -> Block:
    if model_set == "paper-rc":
        return RandomConstant(axis.bias_sigma)
    if model_set == "paper-gm":
        return _gm(axis, name)
    if model_set == "paper-ar":
        return _ar(axis, name)
    if axis.kind == "ar":
        return _ar(axis, name)
    if axis.kind == "gauss-markov" or axis.gm_sigma is not None:
        return _gm(axis, name)
    return RandomConstant(axis.bias_sigma)


def gyro_block(model_set: str, axis: AxisModel) -> Block:
    if model_set == "paper-rc":
        return RandomConstant(axis.bias_sigma)
    if model_set in ("paper-gm", "paper-ar"):
        return White(axis.noise_density)
    if axis.gm_sigma is not None and axis.gm_beta_per_s is not None:
        return GaussMarkov(axis.gm_sigma, axis.gm_beta_per_s, sigma0=axis.gm_sigma)
    return RandomConstant(axis.bias_sigma)
