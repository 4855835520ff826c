import datetime as dt

from drivers import gpstime


def test_gps_epoch_is_week_zero() -> None:
    assert gpstime.utc_to_gps(gpstime.GPS_EPOCH_UTC_NS) == (0, 0.0)


def test_leap_seconds_table() -> None:
    before = gpstime.utc_datetime_to_ns(dt.datetime(2016, 12, 31, 23, 59, 59))
    after = gpstime.utc_datetime_to_ns(dt.datetime(2017, 1, 1))
    assert gpstime.leap_seconds_at_utc(before) == 17
    assert gpstime.leap_seconds_at_utc(after) == 18


def test_round_trip_gps_utc() -> None:
    utc = gpstime.utc_datetime_to_ns(dt.datetime(2025, 7, 8, 19, 34, 0, 250000))
    week, tow = gpstime.utc_to_gps(utc)
    assert week == 2374
    assert gpstime.gps_to_utc_ns(week, tow) == utc


def test_week_rollover_resolved_against_reference() -> None:
    # 2019-04-07 rollover: 10-bit week 0 means full week 2048 for a receiver used in 2019.
    ref = gpstime.utc_datetime_to_ns(dt.datetime(2019, 6, 1))
    assert gpstime.resolve_week(0, ref) == 2048
    # A 2005 capture: 10-bit week 302 -> 1326.
    ref_2005 = gpstime.utc_datetime_to_ns(dt.datetime(2005, 6, 1))
    assert gpstime.resolve_week(302, ref_2005) == 1326


def test_iso_format() -> None:
    utc = gpstime.utc_datetime_to_ns(dt.datetime(2019, 4, 7, 23, 59, 59))
    assert gpstime.utc_ns_to_iso(utc) == "2019-04-07T23:59:59.000Z"


def test_gps_to_utc_right_after_every_leap_second() -> None:
    # the leap count was looked up at GPS - 18 s, 1 s off for up to 5 s after each leap
    # second before 2017 (the importers' times of old drives)
    for y, m in ((1981, 7), (1999, 1), (2012, 7), (2015, 7), (2017, 1)):
        utc = gpstime.utc_datetime_to_ns(dt.datetime(y, m, 1, 0, 0, 0, 500_000, tzinfo=dt.UTC))
        week, tow = gpstime.utc_to_gps(utc)
        assert gpstime.gps_to_utc_ns(week, tow) == utc, (y, m)
