"""The navigator's hot path against its previous, plainer implementation: same floats.

``ReferenceNavigator`` keeps the per-sample code as it was before the speed work (dense
per-window Phi and AR blocks written by slices, attribute-by-attribute mechanisation; the
pose, with its integrity and sigma inflation, is the navigator's own); both filters see the
same records and must produce the very same poses, covariances, NIS records and smoother
epochs (compared by ``repr``/bytes, so even the sign of a zero counts).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.records import ImuSample, TimeQuality
from fusion import kalman, models, offline
from fusion import navigator as navigator_module
from fusion.blocks import AutoRegressive, GaussMarkov, RandomConstant, White
from fusion.config import FilterConfig
from fusion.geodesy import wrap
from fusion.navigator import Navigator, Phase
from fusion.pose import Integrity, Pose, new_pose
from replay.sim.sensors import SimulatedDrive, simulate_drive
from replay.sim.trajectory import paper_drive

SM = models.load_default("rga300ca-paper")
Matrix = Any


class ReferenceNavigator(Navigator):
    """The methods the speed work rewrote, as they were before it."""

    def _mechanize(
        self, t: int, dt: float, sample: tuple[float, ...], prev: tuple[float, ...]
    ) -> None:
        fx = 0.5 * (sample[0] + prev[0])
        fy = 0.5 * (sample[1] + prev[1])
        fz = 0.5 * (sample[2] + prev[2])
        self._mean_dt += 0.01 * (dt - self._mean_dt)
        r = 0.5 * (sample[5] + prev[5]) - self.b_gz0 - self._bgz
        win = self._win
        if self.tilt:
            cr, sr = math.cos(self.roll), math.sin(self.roll)
            cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        else:
            cr, sr, cp, sp = self._level_trig
        fu = cp * fx + sp * (sr * fy + cr * fz)
        fv = cr * fy - sr * fz
        if self.tilt:
            p = 0.5 * (sample[3] + prev[3]) - self.b_gx
            q = 0.5 * (sample[4] + prev[4]) - self.b_gy
            yaw_rate = (q * sr + r * cr) / cp
        else:
            yaw_rate = r
        psi_mid = self.psi + 0.5 * yaw_rate * dt
        cps, sps = math.cos(psi_mid), math.sin(psi_mid)
        if self.tilt:
            du_dth = -sp * fx + cp * (sr * fy + cr * fz)
            du_dph = sp * (cr * fy - sr * fz)
            dv_dph = -sr * fy - cr * fz
            win[5] += cps * du_dth * dt
            win[6] += sps * du_dth * dt
            win[7] += (cps * du_dph - sps * dv_dph) * dt
            win[8] += (sps * du_dph + cps * dv_dph) * dt
            self.roll += (p + (q * sr + r * cr) * sp / cp) * dt
            self.pitch += (q * cr - r * sr) * dt
        fu -= self._bax
        fv -= self._bay
        an = cps * fu - sps * fv
        ae = sps * fu + cps * fv
        self.n += (self.vn + 0.5 * an * dt) * dt
        self.e += (self.ve + 0.5 * ae * dt) * dt
        self.vn += an * dt
        self.ve += ae * dt
        psi = self.psi + yaw_rate * dt
        if psi > math.pi:
            psi -= 2.0 * math.pi
        elif psi <= -math.pi:
            psi += 2.0 * math.pi
        self.psi = psi
        self._yaw_rate, self._an, self._ae = yaw_rate, an, ae
        win[0] += dt
        win[1] += an * dt
        win[2] += ae * dt
        win[3] += cps * dt
        win[4] += sps * dt
        self._win_count += 1
        if self._win_count >= self.config.covariance_every_n:
            self._flush()
        if self._imu_aids:
            self._aids_after_sample(t, (fx, fy, fz), (fu, fv), r)

    def transition(self) -> tuple[Matrix, Matrix, list[int]]:  # type: ignore[override]
        phi, q_values, ar_noise, ticks = self._window()  # type: ignore[misc]
        Q = np.zeros((self.dim, self.dim))
        Q.flat[self._q_index] = q_values
        for s, qb in ar_noise:
            Q[s, s] = qb
        return phi, Q, ticks

    def _window(self) -> Any:
        T, san, sae, sc, ss = self._win[:5]
        phi = self._eye.copy()
        values = [T, T, -sae, san, -sc, ss, -ss, -sc, 0.0 if self._yaw_white else -T]
        q_values = [self._vrw2 * T, self._vrw2 * T, self._arw2 * T]
        if self.tilt:
            values += [*self._win[5:9], -T, -T]
            walk2 = self.config.tilt_gyro_bias_walk**2 * T
            q_values += [self._gy_noise**2 * T, self._gx_noise**2 * T, walk2, walk2]
        for block in self._scalar_blocks:
            if isinstance(block, GaussMarkov):
                f = math.exp(-block.beta_per_s * T)
                values.append(f)
                q_values.append(block.sigma**2 * (1.0 - f * f))
            elif isinstance(block, White):
                values.append(0.0)
                q_values.append(block.density**2 / max(T, 1e-6))
            elif isinstance(block, RandomConstant):
                values.append(1.0)
                q_values.append(block.random_walk**2 * T)
        phi.flat[self._phi_index] = values
        ticks: list[int] = []
        ar_noise: list[tuple[slice, Matrix]] = []
        assert self.time_ns is not None
        for i, at, ar in self._ar_blocks:  # type: ignore[misc]
            steps = ar.ticks(self._ar_t0_ns, self.time_ns) - self._ar_ticks[i]
            if steps:
                pb, qb = ar.transition(T, steps)
                s = slice(at, at + ar.size)
                phi[s, s] = pb
                ar_noise.append((s, qb))
            ticks.append(steps)
        return phi, q_values, ar_noise, ticks

    def _index_layout(self) -> None:
        d = self.dim
        ax, ay, gz = self._block_at
        pairs = [(0, 2), (1, 3), (2, 4), (3, 4), (2, ax), (2, ay), (3, ax), (3, ay), (4, gz)]
        q_pairs = [(2, 2), (3, 3), (4, 4)]
        if self.tilt:
            pairs += [(2, 5), (3, 5), (2, 6), (3, 6), (5, 7), (6, 8)]
            q_pairs += [(5, 5), (6, 6), (7, 7), (8, 8)]
        self._scalar_blocks, self._scalar_at, self._ar_blocks = [], [], []
        for i, (at, (_, block)) in enumerate(zip(self._block_at, self.blocks, strict=True)):
            if isinstance(block, AutoRegressive):
                self._ar_blocks.append((i, at, block))  # type: ignore[arg-type]
            else:
                self._scalar_blocks.append(block)
                self._scalar_at.append((at, at - self._block_at[0]))
                pairs.append((at, at))
                q_pairs.append((at, at))
        self._phi_index = np.array([i * d + j for i, j in pairs])
        self._q_index = np.array([i * d + j for i, j in q_pairs])
        self._eye = np.eye(d)

    def _flush(self) -> None:
        if self._win_count == 0:
            return
        phi, q_values, ar_noise, ticks = self._window()
        P = phi @ self.P @ phi.T
        P.flat[self._q_index] += q_values
        for s, qb in ar_noise:
            P[s, s] += qb
        self.P = self._checked(0.5 * (P + P.T))  # symmetric, positive definite
        base = self._block_at[0]
        xb = self._xb
        for (i, at, ar), steps in zip(self._ar_blocks, ticks, strict=True):  # type: ignore[misc]
            if steps:
                self._ar_ticks[i] += steps
                k = at - base
                xb[k : k + ar.size] = (
                    phi[at : at + ar.size, at : at + ar.size] @ xb[k : k + ar.size]
                )
        for at, k in self._scalar_at:
            xb[k] *= phi[at, at]
        self._refresh_biases()
        self._win = [0.0] * 9
        self._win_count = 0
        if self.record:
            assert self.time_ns is not None
            x = self.state
            self.epochs.append(
                navigator_module.Epoch(self.time_ns, phi, x, self.P.copy(), x, self.P.copy())
            )

    def _set_state(self, x: Matrix) -> None:
        self.n, self.e, self.vn, self.ve = (float(v) for v in x[:4])
        self.psi = wrap(float(x[4]))
        if self.tilt:
            self.pitch, self.roll, self.b_gy, self.b_gx = (float(v) for v in x[5:9])
        self._xb = np.array(x[self._block_at[0] :], dtype=np.float64)
        self._refresh_biases()

    def _refresh_biases(self) -> None:
        base = self._block_at[0]
        self._bax = float(self._xb[self._block_at[0] - base])
        self._bay = float(self._xb[self._block_at[1] - base])
        self._bgz = float(self._xb[self._block_at[2] - base])


@pytest.fixture(scope="module")
def drive() -> SimulatedDrive:
    return simulate_drive(paper_drive(3, duration_s=70, static_start_s=15), SM, seed=3)


def three_axis(records: list[object]) -> Iterator[object]:
    """The drive as a 3-axis IMU would report it: small x/y rates (tilt tracking on)."""
    for i, record in enumerate(records):
        if isinstance(record, ImuSample):
            wobble = 0.002 * math.sin(i * 0.05)
            yield dataclasses.replace(record, gyro_x=wobble, gyro_y=-0.5 * wobble)
        else:
            yield record


def with_gaps(records: list[object]) -> Iterator[object]:
    """IMU samples dropped in bursts of uneven length (odd AR tick counts, clamped dt)."""
    imu = 0
    for record in records:
        if isinstance(record, ImuSample):
            imu += 1
            if imu % 400 < (imu // 400) % 13:
                continue
        yield record


def trace(nav: Navigator, records: list[object]) -> list[str]:
    """Everything the filter says, as text that shows every bit of every float."""
    out: list[str] = []
    for record in records:
        if isinstance(record, ImuSample):
            nav.predict(record)
            out.append(repr(nav.pose()))
        else:
            out.append(repr(nav.update(record)))  # type: ignore[arg-type]
    out.append(nav.P.tobytes().hex())
    out.append(nav.state.tobytes().hex())
    if nav.phase is Phase.RUNNING:
        out.append(nav.covariance.tobytes().hex())
        phi, Q, ticks = nav.transition()
        out += [phi.tobytes().hex(), Q.tobytes().hex(), repr(ticks)]
    out.append(repr(nav.nis_log))
    for epoch in nav.epochs:
        out += [repr(epoch.time_ns), epoch.phi.tobytes().hex(), epoch.x_post.tobytes().hex()]
        out += [epoch.P_prior.tobytes().hex(), epoch.P_post.tobytes().hex()]
    return out


CASES: dict[str, dict[str, Any]] = {
    "paper-ar": {"model_set": "paper-ar"},
    "paper-ar every sample": {"model_set": "paper-ar", "covariance_every_n": 1},
    "paper-ar every 7, recorded": {"model_set": "paper-ar", "covariance_every_n": 7},
    "paper-gm": {"model_set": "paper-gm"},
    "paper-rc": {"model_set": "paper-rc", "gating": False},
    "full": {"model_set": "full"},
    "full, 3-axis, mounted": {"model_set": "full", "mounting_rpy_deg": (1.0, -2.0, 0.5)},
    "paper-ar, gaps": {"model_set": "paper-ar"},
}


@pytest.mark.parametrize("case", list(CASES))
def test_same_floats_as_the_reference(drive: SimulatedDrive, case: str) -> None:
    records = offline.merge(drive.imu, drive.gps, drive.compass)
    if "3-axis" in case:
        records = list(three_axis(records))
    if "gaps" in case:
        records = list(with_gaps(records))
    cfg = dataclasses.replace(
        FilterConfig(declination_deg=math.degrees(drive.declination_rad), init_static_s=10.0),
        **CASES[case],
    )
    record = "recorded" in case
    ours, theirs = Navigator(cfg, SM, record=record), ReferenceNavigator(cfg, SM, record=record)
    a, b = trace(ours, records), trace(theirs, records)
    assert ours.phase is Phase.RUNNING and len(ours.nis_log) > 20
    assert ours.tilt == ("3-axis" in case)
    assert not record or len(ours.epochs) > 100
    assert a == b


def test_ar_cache_is_bounded_and_refills(
    drive: SimulatedDrive, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Many distinct tick counts (gaps): the cache of the AR parts is cleared, not grown."""
    monkeypatch.setattr(navigator_module, "AR_CACHE_SIZE", 2)
    records = list(with_gaps(offline.merge(drive.imu, drive.gps, drive.compass)))
    cfg = FilterConfig(
        model_set="paper-ar", declination_deg=math.degrees(drive.declination_rad),
        init_static_s=10.0, covariance_every_n=3,
    )  # fmt: skip
    ours, theirs = Navigator(cfg, SM), ReferenceNavigator(cfg, SM)
    assert trace(ours, records) == trace(theirs, records)
    assert len(ours._ar_cache) <= 2


def _old_update(P: Matrix, z: Matrix, H: Matrix, R: Matrix, S: Matrix) -> Any:
    K = np.linalg.solve(S, H @ P).T
    dx = K @ z
    ikh = np.eye(P.shape[0]) - K @ H
    P_new = ikh @ P @ ikh.T + K @ R @ K.T
    return dx, 0.5 * (P_new + P_new.T)


@settings(max_examples=50, deadline=None)
@given(
    dim=st.integers(1, 16), rows=st.integers(1, 3), seed=st.integers(0, 2**32 - 1),
    scale=st.floats(1e-9, 1e6),
)  # fmt: skip
def test_kalman_update_same_floats_as_before(dim: int, rows: int, seed: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(dim, dim)) * scale
    P = A @ A.T + np.eye(dim)
    H = rng.normal(size=(rows, dim))
    R = np.diag(rng.uniform(0.1, 2.0, rows))
    z = rng.normal(size=rows)
    S = kalman.innovation(P, H, R)
    dx, P_new = kalman.update(P, z, H, R, S)
    dx_ref, P_ref = _old_update(P, z, H, R, S)
    assert dx.tobytes() == dx_ref.tobytes() and P_new.tobytes() == P_ref.tobytes()
    assert P_new.flags.writeable  # the shared identity is never handed out


@given(
    values=st.lists(st.floats(allow_nan=False), min_size=14, max_size=14),
    age=st.none() | st.floats(allow_nan=False),
    quality=st.sampled_from(list(TimeQuality)),
    time_ns=st.integers(-(2**63), 2**63),
    integrity=st.sampled_from(Integrity),
)
def test_new_pose_is_a_pose(
    values: list[float],
    age: float | None,
    quality: TimeQuality,
    time_ns: int,
    integrity: Integrity,
) -> None:
    others = {"time_ns", "model_set", "gps_age_s", "time_quality", "integrity"}
    floats = [f.name for f in dataclasses.fields(Pose) if f.name not in others]
    kwargs: dict[str, Any] = dict(zip(floats, values, strict=True))
    kwargs.update(time_ns=time_ns, model_set="paper-ar", gps_age_s=age, time_quality=quality)
    kwargs.update(integrity=integrity)
    fast, plain = new_pose(**kwargs), Pose(**kwargs)
    assert type(fast) is Pose and repr(fast) == repr(plain) and fast == plain
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.north_m = 1.0  # type: ignore[misc]
