"""Offline Rauch-Tung-Striebel smoother over a whole drive (closed-loop error-state form).

The navigator, run with ``record=True``, keeps one :class:`~fusion.navigator.Epoch` per
covariance propagation: the transition from the previous epoch, the predicted state and
covariance, and the state and covariance after that epoch's updates.  Going backwards,

    C_k = P_k|k Phi_k+1^T P_k+1|k^-1
    x_k|N = x_k|k + C_k (x_k+1|N - x_k+1|k)
    P_k|N = P_k|k + C_k (P_k+1|N - P_k+1|k) C_k^T

with full nominal states (heading differences wrapped); in the closed loop the predicted
error state is zero, so the state differences are the smoothed error corrections.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drivers.records import TimeQuality
from fusion import kalman
from fusion.config import FilterConfig
from fusion.geodesy import from_ne, wrap
from fusion.navigator import Epoch, Navigator
from fusion.pose import Pose
from fusion.sensor_model import SensorModel
from fusion.stage import FilterStage, NavigatorFactory, navigators

Matrix = NDArray[np.float64]
PSI = 4


@dataclass(frozen=True)
class Smoothed:
    time_ns: int
    x: Matrix
    P: Matrix


def smooth(epochs: list[Epoch]) -> list[Smoothed]:
    """RTS pass over the recorded epochs (oldest first); returns them smoothed."""
    if not epochs:
        return []
    out = [Smoothed(epochs[-1].time_ns, epochs[-1].x_post, epochs[-1].P_post)]
    for k in range(len(epochs) - 2, -1, -1):
        now, nxt, later = epochs[k], epochs[k + 1], out[-1]
        C = kalman.rts_gain(now.P_post, nxt.phi, nxt.P_prior)
        dx = later.x - nxt.x_prior
        dx[PSI] = wrap(float(dx[PSI]))
        x = now.x_post + C @ dx
        x[PSI] = wrap(float(x[PSI]))
        P = now.P_post + C @ (later.P - nxt.P_prior) @ C.T
        out.append(Smoothed(now.time_ns, x, 0.5 * (P + P.T)))
    out.reverse()
    return out


def run(
    records: Iterable[object],
    config: FilterConfig,
    sensor_model: SensorModel,
    gps_interval_s: float | None = None,
    *,
    factory: NavigatorFactory | None = None,
) -> list[Pose]:
    """Filter the drive forwards through a filter stage, then smooth it: poses per epoch.

    Where a fault re-initialised the navigator, each navigator's stretch of the drive is
    smoothed on its own (a smoothed pass must not cross a restart).  ``factory``: of
    navigators with ``record=True`` (default: of ``config`` and ``sensor_model``)."""
    stage = FilterStage(
        factory or navigators(config, sensor_model, record=True),
        gps_interval_s=gps_interval_s,
        keep_retired=True,
    )
    stage.run(records)
    poses: list[Pose] = []
    for nav in [*stage.retired, stage.navigator]:
        poses += _smoothed_poses(nav, config)
    return poses


def _smoothed_poses(nav: Navigator, config: FilterConfig) -> list[Pose]:
    if nav.origin is None:
        return []
    lat0, lon0 = nav.origin
    poses = []
    for s in smooth(nav.epochs):
        lat, lon = from_ne(float(s.x[0]), float(s.x[1]), lat0, lon0)
        sd = np.sqrt(np.maximum(np.diag(s.P)[:5], 0.0))
        poses.append(
            Pose(
                time_ns=s.time_ns,
                lat_rad=lat,
                lon_rad=lon,
                north_m=float(s.x[0]),
                east_m=float(s.x[1]),
                vel_n=float(s.x[2]),
                vel_e=float(s.x[3]),
                heading_rad=float(s.x[PSI]) % (2 * math.pi),
                sigma_north_m=float(sd[0]),
                sigma_east_m=float(sd[1]),
                sigma_vel_n=float(sd[2]),
                sigma_vel_e=float(sd[3]),
                sigma_heading_rad=float(sd[4]),
                model_set=config.model_set,
                gps_age_s=None,
                time_quality=TimeQuality.PPS_LOCKED,
                origin_lat_rad=lat0,
                origin_lon_rad=lon0,
            )
        )
    return poses
