"""memsnav info and memsnav export on real recordings."""

from __future__ import annotations

import csv
import io
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from drivers.records import FixMode, GpsFix, RawChunk, Stamp
from memsnav.cli import main as memsnav
from recorder.export import export
from recorder.info import summarize
from recorder.writer import write_file
from tests.recorder import samples

S = 1_000_000_000


def _drive(path: Path, seconds: int = 10) -> None:
    """1 Hz GPS with an outage from 3 s to 6 s, 10 Hz poses, 100 Hz raw IMU bytes."""
    items: list[object] = []
    for k in range(100 * seconds):
        t = k * S // 100
        items.append(RawChunk("imu", t, b"\xaa\x55" + bytes(22)))
        if k % 10 == 0:
            items.append(samples.pose(samples.UTC0 + t, samples.random.Random(k)))
        if k % 100 == 0 and not 3 <= k // 100 < 6:
            lat, lon = math.radians(45 + k * 1e-6), math.radians(-75 + k * 1e-6)
            stamp = Stamp(t, samples.UTC0 + t)
            fix = GpsFix(stamp, "nmea:GGA", samples.UTC0 + t, FixMode.FIX_3D, lat, lon, 100.0)
            items.append(("gps", fix))
    write_file(path, items, to_utc=lambda ns: samples.UTC0 + ns, metadata={"config": {"k": "v"}})


def test_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "d.mcap"
    _drive(path, seconds=60)
    s = summarize(path)
    by_topic = {c.topic: c for c in s.channels}
    assert by_topic["/imu/raw"].messages == 6000
    assert by_topic["/imu/raw"].rate_hz == pytest.approx(100.0)
    assert by_topic["/imu/raw"].gaps == []
    gps = by_topic["/gps/fix"]
    assert gps.messages == 57 and gps.schema == "memsnav.GpsFix"
    assert [g.seconds for g in gps.gaps] == [pytest.approx(4.0)]  # 2 s -> 6 s
    assert by_topic["/gps/location"].schema == "foxglove.LocationFix"
    assert s.finished and s.time_range == (samples.UTC0, samples.UTC0 + 5999 * S // 100)
    assert memsnav(["info", str(path)]) == 0
    text = capsys.readouterr().out
    assert "/gps/fix" in text and "gap 4.000 s" in text and "config: k=v" in text
    assert memsnav(["info", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["messages"] == s.messages and data["finished"] is True
    # a truncated copy still summarises, and says so
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert memsnav(["info", str(cut)]) == 0
    assert "NOT finished" in capsys.readouterr().out
    assert memsnav(["info", str(path), str(cut), "--json"]) == 0
    both = json.loads(capsys.readouterr().out)
    assert [d["finished"] for d in both] == [True, False]
    # a file that is no recording at all is an error, not an empty "truncated" one
    other = tmp_path / "notes.txt"
    other.write_text("not a recording\n")
    assert memsnav(["info", str(other), str(path)]) == 2
    captured = capsys.readouterr()
    assert "notes.txt: not an MCAP recording" in captured.err
    assert "/gps/fix" in captured.out  # the good file is still listed


def test_export_formats(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "d.mcap"
    _drive(path)
    out = tmp_path / "x.csv"
    assert memsnav(["export", str(path), "--format", "csv", "-o", str(out)]) == 0
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert {r["track"] for r in rows} == {"/gps/fix", "/pose"}
    gps_rows = [r for r in rows if r["track"] == "/gps/fix"]
    assert len(gps_rows) == 7 and float(gps_rows[0]["lat_deg"]) == pytest.approx(45.0)
    assert gps_rows[0]["time_utc"].endswith("Z")

    assert memsnav(["export", str(path), "--format", "geojson", "--topic", "/gps/fix"]) == 0
    geo = json.loads(capsys.readouterr().out)
    (feature,) = geo["features"]
    assert feature["geometry"]["type"] == "LineString"
    # [lon, lat]: the recorded altitude is above mean sea level, not the ellipsoid height
    # RFC 7946 means by a third element, so it is a property
    assert feature["geometry"]["coordinates"][0] == pytest.approx([-75.0, 45.0])
    assert feature["properties"]["alt_m"] == [100.0] * 7

    assert memsnav(["export", str(path), "--format", "gpx"]) == 0
    root = ET.fromstring(capsys.readouterr().out)
    ns = {"g": "http://www.topografix.com/GPX/1/1"}
    tracks = root.findall("g:trk", ns)
    names = [t.find("g:name", ns).text for t in tracks]  # type: ignore[union-attr]
    assert names == ["/pose", "/gps/fix"]  # in order of first appearance
    assert len(tracks[0].findall(".//g:trkpt", ns)) == 100


def test_geojson_follows_rfc_7946(tmp_path: Path) -> None:
    """A track of one point is a Point (a LineString needs two or more positions), and
    no position has a third element: that would be the height above the ellipsoid, and
    the recorded altitude is above mean sea level (it is the property alt_m instead)."""
    path = tmp_path / "short.mcap"
    _drive(path, seconds=1)  # one GPS fix, ten poses
    geo = json.loads(export(path, "geojson"))
    by_track = {f["properties"]["track"]: f for f in geo["features"]}
    gps, pose = by_track["/gps/fix"], by_track["/pose"]
    assert gps["geometry"] == {"type": "Point", "coordinates": pytest.approx([-75.0, 45.0])}
    assert gps["properties"]["points"] == 1 and gps["properties"]["alt_m"] == [100.0]
    assert pose["geometry"]["type"] == "LineString"
    assert len(pose["geometry"]["coordinates"]) == 10
    assert {len(p) for p in pose["geometry"]["coordinates"]} == {2}
    assert "alt_m" not in pose["properties"]  # poses carry no altitude


def test_bursty_raw_channel_has_no_false_gaps(tmp_path: Path) -> None:
    """A GPS port read in bursts (3 reads 1 ms apart every 200 ms): only the real outage."""
    items: list[object] = []
    for epoch in range(100):
        if 40 <= epoch < 50:
            continue  # a 2 s outage
        for k in range(3):
            items.append(RawChunk("gps", epoch * S // 5 + k * 1_000_000, b"$GPGGA"))
    path = tmp_path / "bursty.mcap"
    write_file(path, items, to_utc=lambda ns: samples.UTC0 + ns)
    (raw,) = summarize(path).channels
    assert [round(g.seconds, 3) for g in raw.gaps] == [2.198]
