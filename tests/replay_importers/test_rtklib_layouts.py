"""RTKLIB .pos files in every layout RTKLIB writes: the same epochs, read back alike.

One set of epochs is written as RTKLIB would with each output option (time system,
calendar or week/tow time, lat/lon in degrees or d m s, ECEF, e/n/u baseline, field
separator), with the header lines RTKLIB puts above them, and must parse to the same
fixes as the plain lat/lon/height file.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import pytest

from drivers.gpstime import gps_to_utc_ns, utc_datetime_to_ns, utc_to_gps
from drivers.records import GpsFix, TruthState
from drivers.sirf.ecef import ned_to_ecef, to_ecef
from replay.importers import rtklib_pos
from replay.importers.drive_csv import ParseStats

NS = 1_000_000_000


@dataclass(frozen=True)
class Epoch:
    week: int
    tow_s: float
    lat_deg: float
    lon_deg: float
    h_m: float
    q: int
    ns: int
    sd_n: float
    sd_e: float
    vel_neu: tuple[float, float, float]


EPOCHS = [
    Epoch(2374, 243258.5, 40.0966268, -105.1474483, 1601.474, 1, 21, 0.012, 0.009, (1.0, 2.0, 0.1)),
    Epoch(2374, 243258.75, 40.0967001, -105.1473001, 1601.9, 2, 18, 0.25, 0.31, (-3.0, 0.5, 0.0)),
    Epoch(2374, 243259.0, -0.4, -0.5, 12.0, 5, 7, 1.8, 2.2, (0.0, -7.5, -0.2)),  # near 0/0
]
BASE = (40.0966, -105.1474, 1600.0)  # lat, lon, h of the e/n/u baseline's base


def _gpst_calendar(e: Epoch) -> str:
    """GPS time as RTKLIB writes it: a calendar date in GPST (no leap seconds)."""
    utc_ns = gps_to_utc_ns(e.week, e.tow_s, leap_seconds=0)
    return _calendar(utc_ns)


def _calendar(ns: int) -> str:
    seconds, frac = divmod(ns, NS)
    t = dt.datetime.fromtimestamp(seconds, tz=dt.UTC)
    return t.strftime("%Y/%m/%d %H:%M:%S") + f".{frac // 1_000_000:03d}"


def _utc_ns(e: Epoch) -> int:
    return gps_to_utc_ns(e.week, e.tow_s)


def _time(e: Epoch, how: str) -> str:
    if how == "GPST":
        return _gpst_calendar(e)
    if how == "UTC":
        return _calendar(_utc_ns(e))
    if how == "JST":
        return _calendar(_utc_ns(e) + 9 * 3600 * NS)
    return f"{e.week:4d} {e.tow_s:10.3f}"  # week/tow (GPST)


def _dms(deg: float) -> str:
    a = abs(deg)
    d = math.floor(a)
    m = math.floor((a - d) * 60)
    s = (a - d - m / 60) * 3600
    return f"{'-' if deg < 0 else ''}{d:d} {m:02d} {s:9.6f}"


def _sd_tail(e: Epoch) -> str:
    return f"{e.q:3d} {e.ns:3d} {e.sd_n:8.4f} {e.sd_e:8.4f} {0.02:8.4f} 0.0 0.0 0.0 0.00 0.0"


def _neu_velocity(e: Epoch) -> str:
    vn, ve, vu = e.vel_neu
    return f" {vn:10.5f} {ve:10.5f} {vu:10.5f} 0.05 0.06 0.07 0.0 0.0 0.0"


def llh_file(how: str = "GPST", velocity: bool = True) -> list[str]:
    time_title = "GPST" if how == "week" else how
    lines = [
        "% program   : RTKPOST ver.2.4.3 b34",
        f"% obs start : {_gpst_calendar(EPOCHS[0])} GPST (week2374 243258.5s)",
        "% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=#)",
        f"%  {time_title:<22} latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)"
        "   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio",
    ]
    for e in EPOCHS:
        line = f"{_time(e, how)} {e.lat_deg:14.9f} {e.lon_deg:14.9f} {e.h_m:10.4f} {_sd_tail(e)}"
        lines.append(line + (_neu_velocity(e) if velocity else ""))
    return lines


def dms_file() -> list[str]:
    lines = [
        f"% obs start : {_gpst_calendar(EPOCHS[0])} GPST (week2374 243258.5s)",
        "%  JST                  latitude(d'\")   longitude(d'\")  height(m)   Q  ns   sdn(m)"
        "   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio",
    ]
    for e in EPOCHS:
        lines.append(
            f"{_time(e, 'JST')} {_dms(e.lat_deg)} {_dms(e.lon_deg)} {e.h_m:10.4f} {_sd_tail(e)}"
            + _neu_velocity(e)
        )
    return lines


def xyz_file() -> list[str]:
    lines = [
        "% (x/y/z-ecef=WGS84,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)",
        "%  GPST                  x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)"
        "   sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio",
    ]
    for e in EPOCHS:
        lat, lon = math.radians(e.lat_deg), math.radians(e.lon_deg)
        x, y, z = to_ecef(lat, lon, e.h_m)
        # the epoch's north/east/up covariance rotated into ECEF, as RTKLIB writes it
        p = _ecef_covariance(lat, lon, (e.sd_n**2, e.sd_e**2, 0.02**2))
        sd = [math.sqrt(p[i][i]) for i in range(3)]
        cross = [math.copysign(math.sqrt(abs(c)), c) for c in (p[0][1], p[1][2], p[2][0])]
        vn, ve, vu = e.vel_neu
        vx, vy, vz = ned_to_ecef(lat, lon, vn, ve, -vu)
        lines.append(
            f"{_time(e, 'GPST')} {x:14.4f} {y:14.4f} {z:14.4f} {e.q:3d} {e.ns:3d} "
            + " ".join(f"{v:9.6f}" for v in (*sd, *cross))
            + f" 0.00 0.0 {vx:10.5f} {vy:10.5f} {vz:10.5f}"
        )
    return lines


def _ecef_covariance(
    lat: float, lon: float, neu_variances: tuple[float, float, float]
) -> list[list[float]]:
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    axes = [(-sl * co, -sl * so, cl), (-so, co, 0.0), (cl * co, cl * so, sl)]  # n, e, u
    return [
        [sum(neu_variances[k] * axes[k][i] * axes[k][j] for k in range(3)) for j in range(3)]
        for i in range(3)
    ]


def enu_file(with_ref: bool = True) -> list[str]:
    lines = ["% program   : RTKPOST ver.2.4.3 b34"]
    if with_ref:
        lines.append(f"% ref pos   : {BASE[0]:14.9f} {BASE[1]:14.9f} {BASE[2]:10.4f}")
    lines.append(
        "%  GPST                  e-baseline(m)  n-baseline(m)  u-baseline(m)   Q  ns   sde(m)"
        "   sdn(m)   sdu(m)  sden(m)  sdnu(m)  sdue(m) age(s)  ratio"
    )
    base = to_ecef(math.radians(BASE[0]), math.radians(BASE[1]), BASE[2])
    blat, blon = math.radians(BASE[0]), math.radians(BASE[1])
    for e in EPOCHS[:2]:  # a baseline of a few metres to some km: not the third epoch
        x, y, z = to_ecef(math.radians(e.lat_deg), math.radians(e.lon_deg), e.h_m)
        d = (x - base[0], y - base[1], z - base[2])
        sl, cl, so, co = math.sin(blat), math.cos(blat), math.sin(blon), math.cos(blon)
        east = -so * d[0] + co * d[1]
        north = -sl * co * d[0] - sl * so * d[1] + cl * d[2]
        up = cl * co * d[0] + cl * so * d[1] + sl * d[2]
        lines.append(
            f"{_time(e, 'GPST')} {east:14.4f} {north:14.4f} {up:14.4f} {e.q:3d} {e.ns:3d} "
            f"{e.sd_e:8.4f} {e.sd_n:8.4f} 0.0200 0.0 0.0 0.0 0.00 0.0"
        )
    return lines


def _fixes(lines: list[str], stats: ParseStats | None = None, max_quality: int = 6) -> list[GpsFix]:
    out = list(rtklib_pos.parse_pos(lines, stats=stats, max_quality=max_quality))
    assert all(isinstance(r, GpsFix | TruthState) for r in out)
    return [r for r in out if isinstance(r, GpsFix)]


def _check(got: GpsFix, e: Epoch, *, position_m: float, velocity: bool = True) -> None:
    assert got.time_utc_ns == _utc_ns(e)
    assert (got.gps_week, got.gps_tow_s) == utc_to_gps(_utc_ns(e))
    assert got.lat_rad is not None and got.lon_rad is not None and got.alt_m is not None
    north_m = (got.lat_rad - math.radians(e.lat_deg)) * 6.37e6
    east_m = (got.lon_rad - math.radians(e.lon_deg)) * 6.37e6 * math.cos(got.lat_rad)
    assert math.hypot(north_m, east_m) < position_m
    assert got.alt_m == pytest.approx(e.h_m, abs=max(position_m, 1e-3))
    assert got.num_sats == e.ns
    assert got.sigma_n_m == pytest.approx(e.sd_n, abs=1e-4)
    assert got.sigma_e_m == pytest.approx(e.sd_e, abs=1e-4)
    if velocity:
        vn, ve, vu = e.vel_neu
        assert (got.vel_n, got.vel_e, got.vel_d) == pytest.approx((vn, ve, -vu), abs=1e-4)
    else:
        assert got.vel_n is None and got.speed_mps is None


@pytest.mark.parametrize("how", ["GPST", "UTC", "JST", "week"])
def test_lat_lon_height_in_every_time_system(how: str) -> None:
    fixes = _fixes(llh_file(how))
    assert len(fixes) == len(EPOCHS)
    for got, e in zip(fixes, EPOCHS, strict=True):
        _check(got, e, position_m=1e-3)


def test_degrees_minutes_seconds_keep_the_sign_of_minus_zero_degrees() -> None:
    fixes = _fixes(dms_file())
    assert len(fixes) == len(EPOCHS)
    for got, e in zip(fixes, EPOCHS, strict=True):
        _check(got, e, position_m=1e-3)
    assert fixes[2].lon_rad == pytest.approx(math.radians(-0.5))  # written "-0 30 ..."


def test_ecef_positions_velocities_and_covariances_come_out_north_east() -> None:
    fixes = _fixes(xyz_file())
    assert len(fixes) == len(EPOCHS)
    for got, e in zip(fixes, EPOCHS, strict=True):
        _check(got, e, position_m=2e-3)


def test_enu_baseline_from_the_reference_position() -> None:
    fixes = _fixes(enu_file())
    assert len(fixes) == 2
    for got, e in zip(fixes, EPOCHS[:2], strict=True):
        _check(got, e, position_m=2e-3, velocity=False)


def test_enu_without_a_reference_position_is_refused_line_by_line() -> None:
    stats = ParseStats()
    assert _fixes(enu_file(with_ref=False), stats) == []
    assert stats.bad == stats.rows == 2
    assert "ref pos" in stats.errors[0] and stats.errors[0].startswith("line 3:")


def test_comma_separated_and_whole_seconds() -> None:
    lines = [
        "%  UTC,latitude(deg),longitude(deg),height(m),Q,ns,sdn(m),sde(m),sdu(m),sdne(m),"
        "sdeu(m),sdun(m),age(s),ratio",
        "2025/07/08 19:34:00,40.1,-105.1,1600.0,1,20,0.01,0.02,0.03,0,0,0,0,0",
        "2025/07/08 19:34:01.5,40.1,-105.1,1600.0,1,20,0.01,0.02,0.03,0,0,0,0,0",
    ]
    fixes = _fixes(lines)
    start = utc_datetime_to_ns(dt.datetime(2025, 7, 8, 19, 34, tzinfo=dt.UTC))
    assert [f.time_utc_ns for f in fixes] == [start, start + 1_500_000_000]
    assert fixes[0].sigma_e_m == 0.02 and fixes[0].vel_n is None


def test_no_header_reads_as_gpst_lat_lon_and_bad_lines_are_counted() -> None:
    e = EPOCHS[0]
    good = llh_file("GPST", velocity=False)[-3]
    lines = [
        good,
        good.replace(f"{e.lat_deg:14.9f}", "  not-a-number"),
        "2025/02/30 00:00:00.000 40.0 -105.0 1600.0 1 20 0.01 0.01 0.01",  # no such date
        "2374",  # no time
        "3100 0.0 40.0 -105.0 1600.0 1 20 0.01 0.01 0.01",  # week out of range
        "2025/07/08 19:34:00.000 40.0 -105.0",  # no Q, ns, sd
    ]
    stats = ParseStats()
    fixes = _fixes(lines, stats)
    assert len(fixes) == 1
    _check(fixes[0], e, position_m=1e-3, velocity=False)
    assert stats.rows == 6 and stats.bad == 5 and stats.records == 1
    assert [m.split(":")[0] for m in stats.errors] == ["line 2", "line 3", "line 4", "line 5",
                                                       "line 6"]  # fmt: skip


def test_quality_filter_and_no_solution_lines() -> None:
    lines = llh_file("GPST")
    assert len(_fixes(lines)) == 3
    assert [f.num_sats for f in _fixes(lines, max_quality=2)] == [21, 18]
    no_solution = lines[-1].replace("  5   7", "  0   7")
    assert len(_fixes([*lines[:-1], no_solution])) == 2


def test_a_header_line_further_down_changes_the_layout() -> None:
    xyz = xyz_file()
    lines = [*llh_file("GPST")[:-1], xyz[1], xyz[-1]]  # a second header: ECEF from then on
    fixes = _fixes(lines)
    assert len(fixes) == 3
    _check(fixes[2], EPOCHS[2], position_m=2e-3)
