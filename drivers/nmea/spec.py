"""NMEA-0183 sentence layouts, as in gpsd's "NMEA Revealed".

Each table lists the comma-separated fields after the address field
(``$GPGGA``), in wire order; the decoder and the encoder index fields by
these names, so the layout is written down once.  The field names are
pynmea2's where pynmea2 knows the sentence (see ``tests/drivers/test_nmea.py``,
which checks the two agree).
"""

from __future__ import annotations

import functools
import operator

KNOTS_TO_MPS = 1852.0 / 3600.0
KMH_TO_MPS = 1000.0 / 3600.0

# sentence type -> fields after the address, in wire order
LAYOUTS: dict[str, tuple[str, ...]] = {
    # Global Positioning System fix data
    "GGA": (
        "timestamp",  # hhmmss.ss UTC
        "lat", "lat_dir",  # ddmm.mmmm, N/S
        "lon", "lon_dir",  # dddmm.mmmm, E/W
        "gps_qual",  # 0 none, 1 GPS, 2 DGPS, 3 PPS, 4 RTK, 5 float RTK, 6 DR, 7 manual, 8 sim
        "num_sats",
        "horizontal_dil",  # HDOP
        "altitude", "altitude_units",  # above mean sea level, M
        "geo_sep", "geo_sep_units",  # geoid separation, M
        "age_gps_data", "ref_station_id",
    ),
    # Recommended minimum specific GNSS data
    "RMC": (
        "timestamp",
        "status",  # A valid, V navigation receiver warning
        "lat", "lat_dir", "lon", "lon_dir",
        "spd_over_grnd",  # knots
        "true_course",  # degrees from true north
        "datestamp",  # ddmmyy
        "mag_variation", "mag_var_dir",
        "mode_indicator",  # NMEA 2.3+: A autonomous, D differential, E DR, N not valid
    ),
    # DOP and active satellites
    "GSA": (
        "mode",  # M manual, A automatic
        "mode_fix_type",  # 1 none, 2 2-D, 3 3-D
        "sv_id01", "sv_id02", "sv_id03", "sv_id04", "sv_id05", "sv_id06",
        "sv_id07", "sv_id08", "sv_id09", "sv_id10", "sv_id11", "sv_id12",
        "pdop", "hdop", "vdop",
    ),
    # Satellites in view: up to four (PRN, elevation deg, azimuth deg, SNR dB-Hz) groups
    "GSV": (
        "num_messages", "msg_num", "num_sv_in_view",
        "sv_prn_num_1", "elevation_deg_1", "azimuth_1", "snr_1",
        "sv_prn_num_2", "elevation_deg_2", "azimuth_2", "snr_2",
        "sv_prn_num_3", "elevation_deg_3", "azimuth_3", "snr_3",
        "sv_prn_num_4", "elevation_deg_4", "azimuth_4", "snr_4",
    ),
    # Track made good and ground speed
    "VTG": (
        "true_track", "true_track_sym",  # deg, T
        "mag_track", "mag_track_sym",  # deg, M
        "spd_over_grnd_kts", "spd_over_grnd_kts_sym",  # knots, N
        "spd_over_grnd_kmph", "spd_over_grnd_kmph_sym",  # km/h, K
        "faa_mode",  # NMEA 2.3+: A, D, E, N
    ),
    # Time and date
    "ZDA": ("timestamp", "day", "month", "year", "local_zone", "local_zone_minutes"),
    # Geographic position, latitude / longitude
    "GLL": ("lat", "lat_dir", "lon", "lon_dir", "timestamp", "status", "faa_mode"),
}  # fmt: skip

GSV_SATS_PER_SENTENCE = 4
GSA_PRN_SLOTS = 12


def index(sentence: str, name: str) -> int:
    """Position of field ``name`` in ``sentence``'s field list (after the address)."""
    return LAYOUTS[sentence].index(name)


def checksum(body: bytes) -> int:
    """XOR of all bytes between ``$`` and ``*``, without a per-byte Python loop.

    After ``x ^= x >> 8k`` for k = 64, 32, ..., 1, the low byte holds the XOR of
    the bytes at every position 0..127 exactly once (each position is one sum of
    distinct powers of two).  Longer bodies (not NMEA, but the framer allows a
    larger limit) take the plain loop.
    """
    if len(body) > 128:
        return functools.reduce(operator.xor, body, 0)
    x = int.from_bytes(body, "little")
    x ^= x >> 512
    x ^= x >> 256
    x ^= x >> 128
    x ^= x >> 64
    x ^= x >> 32
    x ^= x >> 16
    x ^= x >> 8
    return x & 0xFF


def sentence(address: str, fields: list[str] | tuple[str, ...]) -> bytes:
    """``$ADDRESS,f1,f2,...*hh\\r\\n`` with the checksum computed."""
    body = (address + "," + ",".join(fields)).encode("ascii")
    return b"$" + body + b"*%02X\r\n" % checksum(body)
