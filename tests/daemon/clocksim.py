"""A simulated host clock, PPS line, GPS receiver and IMU for timebase tests.

True time is GPS ns.  The host's monotonic clock runs ``host_ppm`` fast; PPS
edges are stamped with Gaussian jitter; serial messages arrive late by a
uniform jitter on top of their wire time and a known fixed latency.
"""

from __future__ import annotations

import heapq
import random
from collections.abc import Iterator
from dataclasses import dataclass

from daemon.arrival import first_byte_host_ns
from drivers.gpstime import GPS_EPOCH_UTC_NS, NS_PER_S, WEEK_NS
from drivers.records import GpsTimeMark, PpsEdge, Stamp

H0 = 5_000_000_000_000  # host monotonic at the start (about 83 minutes after boot)


@dataclass(frozen=True)
class Event:
    host_ns: int
    kind: str  # "pps" | "mark" | "imu"
    edge: PpsEdge | None = None
    mark: GpsTimeMark | None = None
    mark_first_byte_ns: int = 0
    true_gps_ns: int = 0  # imu: true measurement time; mark: the second it states
    imu_first_byte_ns: int = 0


@dataclass
class ClockSim:
    start_gps_ns: int
    duration_s: float
    host_ppm: float = 50.0
    pps_jitter_ns: float = 5_000.0
    serial_jitter_ns: float = 2_000_000.0
    imu_rate_hz: float = 20.0
    imu_clock_ppm: float = -20.0  # the IMU's own crystal
    imu_latency_ns: int = 1_500_000  # measurement -> first byte leaves (known, configured)
    imu_baud: int = 38400
    imu_len: int = 24
    gps_baud: int = 4800
    gps_len: int = 72
    gps_delay_ns: int = 150_000_000  # top of second -> first byte of the time message
    pps_gap: tuple[float, float] | None = None  # seconds after start with no PPS edges
    leap_seconds: int = 18  # GPS-UTC the receiver states (None-able via mark_style)
    mark_style: str = "week"  # "week": week/tow + leap; "utc": UTC only (NMEA)
    leap_change_gps_s: int | None = None  # GPS second from which leap_seconds+1 holds
    seed: int = 1
    host_step: tuple[float, int] | None = None  # (seconds after start, ns the host jumps)

    def host(self, gps_ns: float) -> int:
        host = H0 + round((gps_ns - self.start_gps_ns) * (1 + self.host_ppm * 1e-6))
        if self.host_step is not None and gps_ns - self.start_gps_ns >= self.host_step[0] * 1e9:
            host += self.host_step[1]
        return host

    def leap_at(self, gps_s: int) -> int:
        if self.leap_change_gps_s is not None and gps_s >= self.leap_change_gps_s:
            return self.leap_seconds + 1
        return self.leap_seconds

    def utc_of(self, gps_ns: int) -> int:
        return GPS_EPOCH_UTC_NS + gps_ns - self.leap_at(gps_ns // NS_PER_S) * NS_PER_S

    def events(self) -> Iterator[Event]:
        rng = random.Random(self.seed)
        heap: list[tuple[int, int, Event]] = []
        n = 0
        end = self.start_gps_ns + round(self.duration_s * NS_PER_S)
        first_s = -(-self.start_gps_ns // NS_PER_S)
        for sec in range(first_s, end // NS_PER_S + 1):
            t = sec * NS_PER_S
            since = (t - self.start_gps_ns) / NS_PER_S
            in_gap = self.pps_gap is not None and self.pps_gap[0] <= since < self.pps_gap[1]
            if not in_gap:
                h = self.host(t) + round(rng.gauss(0, self.pps_jitter_ns))
                edge = PpsEdge(host_ns=h, sequence=sec - first_s, source="sim")
                heap.append((h, n, Event(h, "pps", edge=edge)))
                n += 1
            send = t + self.gps_delay_ns + rng.randrange(0, 50_000_000)
            wire = self.gps_len * 10 * NS_PER_S // self.gps_baud
            arrival = self.host(send + wire) + rng.randrange(0, round(self.serial_jitter_ns))
            first = first_byte_host_ns(arrival, 0, self.gps_len, self.gps_baud, 0)
            leap = self.leap_at(sec)
            if self.mark_style == "week":
                week, tow_ns = divmod(t, WEEK_NS)
                mark = GpsTimeMark(
                    stamp=Stamp(arrival_ns=arrival),
                    source="sirf:41",
                    utc_ns=self.utc_of(t),
                    gps_week=week,
                    gps_tow_s=tow_ns / NS_PER_S,
                    leap_seconds=leap,
                )
            else:
                mark = GpsTimeMark(
                    stamp=Stamp(arrival_ns=arrival), source="nmea:GGA", utc_ns=self.utc_of(t)
                )
            heap.append(
                (arrival, n, Event(arrival, "mark", mark=mark, mark_first_byte_ns=first,
                                   true_gps_ns=t))
            )  # fmt: skip
            n += 1
        period = NS_PER_S / self.imu_rate_hz * (1 + self.imu_clock_ppm * 1e-6)
        i = 0
        while True:
            m = self.start_gps_ns + round(i * period)
            if m >= end:
                break
            wire = self.imu_len * 10 * NS_PER_S // self.imu_baud
            arrival = self.host(m + self.imu_latency_ns + wire) + rng.randrange(
                0, round(self.serial_jitter_ns)
            )
            first = first_byte_host_ns(arrival, 0, self.imu_len, self.imu_baud, 0)
            heap.append((arrival, n, Event(arrival, "imu", true_gps_ns=m, imu_first_byte_ns=first)))
            n += 1
            i += 1
        heapq.heapify(heap)
        while heap:
            yield heapq.heappop(heap)[2]
