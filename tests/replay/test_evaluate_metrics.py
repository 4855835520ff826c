"""Evaluation maths: errors against truth, pooled RMS, the Table 4 layout."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from replay.metrics import (
    PAPER_TABLE4,
    ErrorSeries,
    Track,
    coverage_notes,
    format_table4,
    local_ne,
    markdown_table4,
    parse_intervals,
    position_errors,
    rms_row,
)

LAT0, LON0 = math.radians(51.08), math.radians(-114.13)


def _track(north: np.ndarray, east: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # invert local_ne to first order (exact enough at these scales for a test)
    n1, e1 = local_ne(np.array([LAT0 + 1e-6]), np.array([LON0 + 1e-6]), LAT0, LON0)
    return LAT0 + north * 1e-6 / n1[0], LON0 + east * 1e-6 / e1[0]


def test_local_ne_scale() -> None:
    north, east = local_ne(np.array([LAT0 + math.radians(1 / 60)]), np.array([LON0]), LAT0, LON0)
    assert north[0] == pytest.approx(1853.0, rel=2e-3)  # one arc minute of latitude at 51 deg N
    assert east[0] == 0.0


def test_constant_offset_is_recovered_at_truth_epochs() -> None:
    t_truth = np.arange(0, 60_000_000_000, 100_000_000)  # 10 Hz truth
    n_truth = 10.0 * t_truth / 1e9
    e_truth = 50.0 * np.sin(t_truth / 1e10)
    lat_t, lon_t = _track(n_truth, e_truth)
    t_est = np.arange(5_000_000_000, 50_000_000_000, 10_000_000)  # 100 Hz estimate, 5-50 s
    n_est = 10.0 * t_est / 1e9 + 3.0
    e_est = 50.0 * np.sin(t_est / 1e10) - 4.0
    lat_e, lon_e = _track(n_est, e_est)
    err = position_errors(Track.of(t_est, lat_e, lon_e), Track.of(t_truth, lat_t, lon_t))
    assert err.time_s[0] == pytest.approx(5.0)
    assert err.time_s[-1] <= 50.0
    assert np.allclose(err.north_m, 3.0, atol=2e-3)
    assert np.allclose(err.east_m, -4.0, atol=2e-3)


def test_gaps_in_the_estimate_are_left_out() -> None:
    t_truth = np.arange(0, 10_000_000_000, 100_000_000)
    lat_t, lon_t = _track(np.zeros(len(t_truth)), np.zeros(len(t_truth)))
    t_est = np.concatenate(
        [
            np.arange(0, 3_000_000_000, 10_000_000),
            np.arange(7_000_000_000, 10_000_000_000, 10_000_000),
        ]
    )
    lat_e, lon_e = _track(np.ones(len(t_est)), np.zeros(len(t_est)))
    err = position_errors(Track.of(t_est, lat_e, lon_e), Track.of(t_truth, lat_t, lon_t))
    assert not np.any((err.time_s > 3.0) & (err.time_s < 7.0))
    assert len(err.time_s) > 50


def test_rms_is_pooled_over_runs() -> None:
    a = ErrorSeries(np.arange(3.0), np.array([3.0, 3.0, 3.0]), np.array([4.0, 4.0, 4.0]))
    b = ErrorSeries(np.arange(1.0), np.array([0.0]), np.array([0.0]))
    empty = ErrorSeries(np.zeros(0), np.zeros(0), np.zeros(0))
    row = rms_row("paper-ar", 5, [a, b, empty])
    assert row.runs == 2
    assert row.samples == 4
    assert row.rms_north_m == pytest.approx(math.sqrt(27 / 4))
    assert row.rms_east_m == pytest.approx(math.sqrt(48 / 4))
    assert row.rms_h_m == pytest.approx(math.sqrt(75 / 4))
    assert set(row.as_json()) == {
        "model", "interval_s", "rms_north_m", "rms_east_m", "rms_h_m", "runs", "coverage",
    }  # fmt: skip
    assert row.coverage == 1.0  # no truth_epochs given: each covers what it has
    assert math.isnan(rms_row("full", 1, [empty]).rms_h_m)
    # no estimate at all: null in JSON (which has no NaN), strict encoders accept it
    nothing = rms_row("full", 1, [empty]).as_json()
    assert nothing["rms_h_m"] is None and nothing["runs"] == 0
    json.dumps(nothing, allow_nan=False)


def test_coverage_counts_the_truth_epochs_without_an_estimate() -> None:
    # 20 s standing, then driving north at 2 m/s for 80 s
    t_truth = np.arange(0, 100, dtype=np.int64) * 1_000_000_000
    north_m = 2.0 * np.maximum(np.arange(100.0) - 20.0, 0.0)
    lat, lon = _track(north_m, np.zeros(100))
    truth = Track.of(t_truth, lat, lon)
    # a filter that started after the standstill (init) covers everything that counts
    from_10 = position_errors(Track.of(t_truth[10:], lat[10:], lon[10:]), truth)
    assert from_10.coverage == 1.0 and from_10.truth_epochs == 100 - 22  # 4 m away at 22 s
    late = position_errors(Track.of(t_truth[62:], lat[62:], lon[62:]), truth)  # from 62 s
    assert late.covered_epochs == 38 and late.coverage == pytest.approx(38 / 78)
    never = position_errors(Track.of(t_truth[:1], lat[:1], lon[:1]), truth)  # one pose: none
    assert never.coverage == 0.0
    row = rms_row("full", 1, [late, never, from_10])
    assert row.runs == 2 and row.coverage == pytest.approx((38 + 78) / (3 * 78))
    assert row.as_json()["coverage"] == pytest.approx(row.coverage)
    notes = coverage_notes([row, rms_row("full", 60, [never]), rms_row("full", 5, [from_10])])
    assert len(notes) == 2  # full coverage: no note
    assert notes[0].startswith("note: full at 1 s has an estimate at 50% ")
    assert notes[1] == ("note: full at 60 s: no estimate at all (the filter never started "
                        "on any drive)")  # fmt: skip


def test_paper_table_is_consistent() -> None:
    # the paper's horizontal RMS is the hypot of its north and east RMS
    for (model, interval), (n, e, h) in PAPER_TABLE4.items():
        assert math.hypot(n, e) == pytest.approx(h, abs=2e-3), (model, interval)


def test_table_layout() -> None:
    one = ErrorSeries(np.arange(2.0), np.array([1.0, 1.0]), np.array([2.0, 2.0]))
    rows = [rms_row(m, i, [one]) for i in (60, 1) for m in ("full", "paper-gm", "paper-ar")]
    text = format_table4(rows)
    lines = text.splitlines()
    assert "north RMS" in lines[0] and "paper H" in lines[0]
    assert lines[2].split()[:3] == ["1", "s", "paper-ar"]
    assert "5.10" in lines[2]  # the paper's 1 s AR horizontal RMS next to ours
    assert lines[4].split()[0] == "full" and lines[4].endswith("-")
    md = markdown_table4(rows)
    assert md.count("\n") == 1 + len(rows)
    assert "| 60 s | paper-gm | 1.00 | 2.00 | 2.24 | 1 | 276.48 | 149.96 | 314.53 |" in md


def test_parse_intervals() -> None:
    assert parse_intervals("1,5,10,20,30,60") == (1, 5, 10, 20, 30, 60)
    for bad in ("", "1,1", "0,5", "a"):
        with pytest.raises(ValueError, match="intervals"):
            parse_intervals(bad)
