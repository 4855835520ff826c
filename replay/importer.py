"""``memsnav import``: a public dataset (IMU CSV + GNSS CSV or RTKLIB .pos) -> MCAP.

The file written has the layout of a recording's decoded channels: IMU
samples on ``/imu/imu``, GNSS fixes on ``/gps/fix`` and the same GNSS solution
again as the truth channel ``/truth``, so that ``memsnav replay --decoded`` and
``memsnav evaluate`` run on it like on a field drive.  There are no raw
channels: the dataset has no device bytes.

Options come from the ``[import]`` table of ``--config FILE`` (strict, see
:class:`ImportConfig`); the defaults suit ``drive0708`` (rtklibexplorer
GNSS_IMU): its IMU rows are stamped about 65 ms late, and the sensor sits
upside down and turned around in the car (z up, x backwards) with a small
tilt, which the importer rotates into the body frame (forward-right-down).
"""

from __future__ import annotations

import heapq
import json
import math
import tomllib
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daemon.config import parse_config
from drivers.records import GpsFix, ImuSample, TruthState
from drivers.tables import ConfigError, from_table
from recorder import topics
from recorder.writer import write_file
from replay.importers import drive_csv
from replay.importers.drive_csv import ParseStats, rotation_rpy
from replay.importers.rtklib_pos import parse_pos
from replay.runner import CONFIG_METADATA

# drive0708: upstream's mounting is a turn of roll/pitch/yaw [180, 0, 180] deg (sensor z
# up, x backwards) followed by a tilt of [0, -6.79, 5.35] deg; both as one rotation below.
DRIVE0708_FLIP_RPY_DEG = (180.0, 0.0, 180.0)
DRIVE0708_TILT_RPY_DEG = (0.0, -6.79, 5.35)


def compose_rpy(*rotations_deg: tuple[float, float, float]) -> tuple[float, float, float]:
    """One roll/pitch/yaw (deg, Z-Y-X) equal to applying the rotations one after another.

    Each rotation maps the previous frame into the next (``v_next = C v_prev``
    with ``C = rotation_rpy(...)``), so the first argument acts on the sensor.
    """
    total: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    for rpy in rotations_deg:
        c = rotation_rpy(*(math.radians(a) for a in rpy))
        total = tuple(
            tuple(sum(c[i][k] * total[k][j] for k in range(3)) for j in range(3)) for i in range(3)
        )
    roll = math.atan2(total[2][1], total[2][2])
    pitch = -math.asin(max(-1.0, min(1.0, total[2][0])))
    yaw = math.atan2(total[1][0], total[0][0])
    return (math.degrees(roll), math.degrees(pitch), math.degrees(yaw))


DRIVE0708_MOUNTING_RPY_DEG = compose_rpy(DRIVE0708_FLIP_RPY_DEG, DRIVE0708_TILT_RPY_DEG)

# a file that loses more than this share of its rows to bad rows or time order gets a
# warning: a broken file, not the odd glitch (drive0708 loses none)
WARN_SKIPPED_SHARE = 0.1


@dataclass(frozen=True, slots=True)
class ImportConfig:
    """The ``[import]`` table."""

    # sensor -> body (forward-right-down) rotation, roll/pitch/yaw in deg, Z-Y-X; [] = as logged
    mounting_rpy_deg: tuple[float, ...] = DRIVE0708_MOUNTING_RPY_DEG
    imu_time_offset_s: float = -0.065  # added to every IMU time (drive0708: rows ~65 ms late)
    max_quality: int = 6  # GNSS Q above this is left out (RTKLIB's: 1 fix .. 6 ppp)
    truth_max_quality: int = drive_csv.TRUTH_MAX_QUALITY  # and above this not truth either
    imu_port: str = "imu"
    gps_port: str = "gps"
    # the sensor model recorded with the drive (a shipped name, or a path to a model TOML)
    sensor_model: str = "icm45686-drive0708"

    def __post_init__(self) -> None:
        if len(self.mounting_rpy_deg) not in (0, 3):
            raise ValueError("mounting_rpy_deg must be [roll, pitch, yaw] or []")

    @property
    def mounting(self) -> tuple[float, float, float] | None:
        m = self.mounting_rpy_deg
        return (m[0], m[1], m[2]) if m else None


def load_import_config(path: Path | None) -> tuple[ImportConfig, dict[str, Any]]:
    """The ``[import]`` table of ``path``, and its ``[filter]`` table (recorded with the drive)."""
    if path is None:
        return ImportConfig(), {}
    with open(path, "rb") as f:
        data = tomllib.load(f)
    unknown = set(data) - {"import", "filter"}
    if unknown:
        raise ConfigError(f"{path}: unknown table {sorted(unknown)[0]!r} (known: import, filter)")
    return from_table(ImportConfig, data.get("import"), "import"), dict(data.get("filter", {}))


def recorded_config_text(config: ImportConfig, filter_table: Mapping[str, Any]) -> str:
    """The memsnav config recorded with an imported drive (replay and evaluate use it)."""
    lines = [
        "# written by memsnav import",
        "[daemon]",
        f"sensor_model = {_toml(config.sensor_model)}",
    ]
    lines += _toml_table("filter", filter_table)
    text = "\n".join(lines) + "\n"
    parse_config(text, "import [filter]")  # strict: a bad key fails here, named
    return text


def _toml_table(name: str, table: Mapping[str, Any]) -> list[str]:
    lines = ["", f"[{name}]"]
    subtables = []
    for key, value in table.items():
        if isinstance(value, Mapping):
            subtables.append((f"{name}.{key}", value))
        else:
            lines.append(f"{key} = {_toml(value)}")
    for sub_name, sub in subtables:
        lines += _toml_table(sub_name, sub)
    return lines


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


@dataclass(slots=True)
class ImportSummary:
    imu_samples: int = 0
    gps_fixes: int = 0
    truth_states: int = 0
    gnss_outside_imu: int = 0  # GNSS epochs before the first IMU sample or after the last
    imu_stats: ParseStats = field(default_factory=ParseStats)
    gnss_stats: ParseStats = field(default_factory=ParseStats)

    @property
    def usable(self) -> bool:
        """Something to evaluate: IMU samples and GNSS fixes both."""
        return self.imu_samples > 0 and self.gps_fixes > 0

    @property
    def warnings(self) -> list[str]:
        """One line per file that lost more than ``WARN_SKIPPED_SHARE`` of its rows."""
        out = []
        for name, stats in (("IMU", self.imu_stats), ("GNSS", self.gnss_stats)):
            lost = stats.out_of_order + stats.bad
            if stats.rows and lost > WARN_SKIPPED_SHARE * stats.rows:
                out.append(
                    f"{name}: {lost} of {stats.rows} rows skipped ({lost / stats.rows:.0%}): "
                    f"{stats.out_of_order} out of time order, {stats.bad} that do not parse"
                )
        return out

    def as_dict(self) -> dict[str, object]:
        return {
            "written": self.usable,
            "imu_samples": self.imu_samples,
            "gps_fixes": self.gps_fixes,
            "truth_states": self.truth_states,
            "imu_duplicates_skipped": self.imu_stats.duplicates,
            "imu_out_of_order_skipped": self.imu_stats.out_of_order,
            "gnss_out_of_order_skipped": self.gnss_stats.out_of_order,
            "gnss_outside_imu_skipped": self.gnss_outside_imu,
            "imu_bad_rows": self.imu_stats.bad,
            "gnss_bad_rows": self.gnss_stats.bad,
            "errors": self.imu_stats.errors + self.gnss_stats.errors,
            "warnings": self.warnings,
        }


def _time_of(item: ImuSample | GpsFix | TruthState) -> int:
    if isinstance(item, TruthState):
        return item.time_ns
    assert item.stamp.time_ns is not None
    return item.stamp.time_ns


def merged(
    imu: Iterable[ImuSample], gnss: Iterable[GpsFix | TruthState]
) -> Iterator[ImuSample | GpsFix | TruthState]:
    """Both streams in time order (each already is); GNSS first on equal times."""
    keyed_gnss = ((_time_of(x), 0, x) for x in gnss)
    keyed_imu = ((_time_of(x), 1, x) for x in imu)
    for _, _, item in heapq.merge(keyed_gnss, keyed_imu, key=lambda k: (k[0], k[1])):
        yield item


def within_imu_span(
    stream: Iterable[ImuSample | GpsFix | TruthState], summary: ImportSummary
) -> Iterator[ImuSample | GpsFix | TruthState]:
    """The merged stream without the GNSS epochs outside the IMU's time span (counted in
    ``summary.gnss_outside_imu``): there is nothing to navigate with there, and truth
    that no estimate can reach would be scored as epochs the filter missed (a GNSS
    solution of the whole drive with the IMU of a part of it, say).  Bounded memory: only
    the GNSS since the last IMU sample is held back."""
    held: list[ImuSample | GpsFix | TruthState] = []
    first_imu_ns: int | None = None
    for item in stream:
        if not isinstance(item, ImuSample):
            held.append(item)
            continue
        if first_imu_ns is None:
            first_imu_ns = _time_of(item)
            early = [g for g in held if _time_of(g) < first_imu_ns]
            summary.gnss_outside_imu += sum(isinstance(g, GpsFix) for g in early)
            held = held[len(early) :]  # time order: the early ones come first
        yield from held
        held.clear()
        yield item
    summary.gnss_outside_imu += sum(isinstance(g, GpsFix) for g in held)


def import_dataset(
    output: Path,
    imu_csv: Path,
    *,
    gnss_csv: Path | None = None,
    rtklib_pos: Path | None = None,
    config: ImportConfig | None = None,
    filter_table: Mapping[str, Any] | None = None,
) -> ImportSummary:
    """Write ``output`` from an IMU CSV and one GNSS solution (CSV or RTKLIB .pos).

    Nothing is written (an existing ``output`` is left as it was) unless both files gave
    records: a swapped or wrong file shows in the summary's errors instead."""
    if (gnss_csv is None) == (rtklib_pos is None):
        raise ValueError("give exactly one GNSS solution: a GNSS CSV or an RTKLIB .pos file")
    config = config or ImportConfig()
    recorded = recorded_config_text(config, filter_table or {})
    summary = ImportSummary()
    gnss_path = gnss_csv if gnss_csv is not None else rtklib_pos
    assert gnss_path is not None
    imu_topic = topics.record(config.imu_port, ImuSample)
    gps_topic = topics.record(config.gps_port, GpsFix)

    def counted(counts: Counter[str]) -> bool:  # the file is kept when usable
        summary.imu_samples, summary.gps_fixes = counts[imu_topic], counts[gps_topic]
        summary.truth_states = counts[topics.TRUTH]
        return summary.usable

    with (
        open(imu_csv, encoding="utf-8") as imu_file,
        open(gnss_path, encoding="utf-8") as gnss_file,
    ):
        imu = drive_csv.parse_imu(
            imu_file,
            imu_time_offset_s=config.imu_time_offset_s,
            mounting_rpy_deg=config.mounting,
            stats=summary.imu_stats,
        )
        gnss: Iterator[GpsFix | TruthState]
        if gnss_csv is not None:
            gnss = drive_csv.parse_gnss(
                gnss_file,
                max_quality=config.max_quality,
                truth_max_quality=config.truth_max_quality,
                stats=summary.gnss_stats,
            )
        else:
            gnss = parse_pos(
                gnss_file,
                max_quality=config.max_quality,
                truth_max_quality=config.truth_max_quality,
                stats=summary.gnss_stats,
            )
        write_file(
            output,
            _items(within_imu_span(merged(imu, gnss), summary), config),
            to_utc=lambda ns: ns,  # imported stamps are already UTC: arrival = measurement
            metadata={
                "import": _metadata(config, imu_csv, gnss_path),
                CONFIG_METADATA: {"text": recorded, "source": "memsnav import"},
            },
            keep_if=counted,
        )
    return summary


def _items(
    stream: Iterable[ImuSample | GpsFix | TruthState], config: ImportConfig
) -> Iterator[TruthState | tuple[str, ImuSample | GpsFix]]:
    for item in stream:
        if isinstance(item, TruthState):
            yield item
        elif isinstance(item, ImuSample):
            yield (config.imu_port, item)
        else:
            yield (config.gps_port, item)


def _metadata(config: ImportConfig, imu_csv: Path, gnss: Path) -> dict[str, str]:
    mounting = config.mounting
    return {
        "imu_source": imu_csv.name,
        "gnss_source": gnss.name,
        "imu_frame": "body (forward-right-down)" if mounting else "sensor, as logged",
        "mounting_rpy_deg": ", ".join(f"{a:.4f}" for a in mounting) if mounting else "",
        "imu_time_offset_s": repr(config.imu_time_offset_s),
        "truth": "the GNSS solution (also the GPS input)",
    }
