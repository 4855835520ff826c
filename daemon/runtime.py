"""The live daemon: device sessions, PPS, the pipeline, recorder, MQTT, sd_notify, signals.

Everything runs in one asyncio loop except the recorder's writer thread.
Device sessions, the PPS reader, the MQTT publisher and the status loop are
supervised tasks (:class:`daemon.session.Supervisor`).  Readers call
:meth:`Pipeline.feed` straight from the loop's reader callback, so an IMU
packet is framed, stamped, filtered and its pose queued for MQTT before the
loop does anything else.

Signals: SIGTERM/SIGINT stop (the recording is closed with its summary
within ``stop_timeout_s``); SIGHUP rotates the recording and reopens the
log file.  The systemd watchdog is petted only while :meth:`Daemon.healthy`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from daemon import payloads
from daemon.config import Config
from daemon.foxglove import FoxgloveServer
from daemon.logs import LogSetup
from daemon.mqtt import MqttPublisher
from daemon.pipeline import (
    NullOutput,
    Pipeline,
    PipelineOutput,
    load_sensor_model,
)
from daemon.sdnotify import Notifier
from daemon.session import DeviceSession, PpsSession, Supervisor
from drivers.jsonout import record_to_json
from drivers.records import ClockState, DeviceReply, GpsFix, PpsEdge, RawChunk, Record
from fusion import sensor_model as fusion_sensor_model
from fusion.navigator import MagneticModel
from fusion.pose import Pose
from fusion.stage import NavigatorFactory
from recorder.writer import LogHandler, Recorder, software_version

log = logging.getLogger("memsnav.daemon")

STARTUP_GRACE_S = 10.0  # the watchdog is petted while devices come up
MAX_EVENTS = 20  # recent events kept in the status
GIL_SWITCH_INTERVAL_S = 0.001
IDENTITY_REPLIES = ("serial", "version", "banner")  # DeviceReply kinds kept as metadata


class RecorderOutput(NullOutput):
    def __init__(self, recorder: Recorder) -> None:
        self.recorder = recorder
        self._identity: dict[str, dict[str, str]] = {}

    def on_raw(self, chunk: RawChunk) -> None:
        self.recorder.write_raw(chunk)

    def on_record(self, port: str, record: Record) -> None:
        self.recorder.write_record(port, record)
        if isinstance(record, DeviceReply) and record.kind in IDENTITY_REPLIES:
            # What a device says about itself goes into the file's metadata too,
            # so a recording names the serial numbers and firmware it came from.
            table = self._identity.setdefault(port, {"protocol": record.device})
            table[record.kind] = record.text or str(record.value)
            self.recorder.set_metadata(f"device:{port}", table)

    def on_pps(self, edge: PpsEdge) -> None:
        self.recorder.write_pps(edge)

    def on_clock(self, state: ClockState) -> None:
        self.recorder.write_clock(state)

    def on_pose(self, pose: Pose) -> None:
        self.recorder.write_pose(pose)

    def on_status(self, status: dict[str, object]) -> None:
        self.recorder.write_status(status)


class MqttOutput(NullOutput):
    def __init__(self, publisher: MqttPublisher, publish_fixes: bool) -> None:
        self.publisher = publisher
        self.publish_fixes = publish_fixes

    def on_record(self, port: str, record: Record) -> None:
        if self.publish_fixes and isinstance(record, GpsFix):
            fix = record_to_json(record)
            fix["device"] = port
            self.publisher.publish(payloads.GPS_FIX, payloads.dumps(fix))

    def on_pose(self, pose: Pose) -> None:
        self.publisher.publish(payloads.POSE, payloads.dumps(payloads.pose_payload(pose)))

    def on_status(self, status: dict[str, object]) -> None:
        self.publisher.publish_status(payloads.dumps(status))


class Daemon:
    def __init__(
        self,
        config: Config,
        *,
        notifier: Notifier | None = None,
        logs: LogSetup | None = None,
        extra_outputs: Sequence[PipelineOutput] = (),
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
        magnetic_model: MagneticModel | None = None,
        navigator_factory: NavigatorFactory | None = None,
    ) -> None:
        """``navigator_factory``: the filter stage's navigators (default: of the config;
        the fault-injection tests hand in failing ones)."""
        self.config = config
        self.notifier = notifier or Notifier()
        self.logs = logs
        self.monotonic_ns = monotonic_ns
        self.started_ns = monotonic_ns()
        self.state = "starting"
        self.events: deque[dict[str, object]] = deque(maxlen=MAX_EVENTS)
        self.event_counts: dict[str, int] = {}
        self._events_lock = threading.Lock()
        offset = time.time_ns() - time.monotonic_ns()
        model = load_sensor_model(config.daemon.sensor_model) if config.daemon.run_filter else None
        self.pipeline = Pipeline(
            config,
            (),
            free_running_offset_ns=offset,
            sensor_model=model,
            magnetic_model=magnetic_model,
            navigator_factory=navigator_factory,
        )

        def to_utc(host_ns: int) -> int:
            # log_time: the host clock at arrival, by the realtime-monotonic offset of
            # the start (as rosbag2): never steps back, at PPS lock or when the host's
            # clock is set; the GPS-locked measurement time is the publish_time
            return host_ns + offset

        self.recorder = Recorder(
            config.recorder,
            metadata={
                "memsnav": {"version": software_version(), "vehicle": config.daemon.vehicle},
                "config": {"source": config.source, "text": config.text},
                **(
                    {}
                    if model is None
                    else {
                        "sensor_model": {
                            "name": config.daemon.sensor_model,
                            "toml": fusion_sensor_model.dumps(model),
                        }
                    }
                ),
            },
            attachments={Path(config.source).name or "memsnav.toml": config.text.encode()},
            on_status=self._recorder_event,
            to_utc=to_utc,
        )
        outputs: list[PipelineOutput] = [RecorderOutput(self.recorder)]
        self.mqtt: MqttPublisher | None = None
        if config.mqtt.enabled:
            self.mqtt = MqttPublisher(config.mqtt, config.daemon.vehicle)
            outputs.append(MqttOutput(self.mqtt, config.mqtt.publish_fixes))
        self.foxglove: FoxgloveServer | None = None
        if config.foxglove.enabled:  # started in run(): the listening port is taken then
            self.foxglove = FoxgloveServer(config.foxglove, to_utc, config.daemon.vehicle)
            outputs.append(self.foxglove)
        outputs.extend(extra_outputs)
        self.pipeline.outputs = outputs
        self.sessions = {
            name: DeviceSession(name, dev, self._feed, self.event)
            for name, dev in config.devices.items()
        }
        self.pps_session = PpsSession(config.pps, self._on_edge, self.event)
        self.supervisor = Supervisor(self.event)
        self._stop = asyncio.Event()
        self._pps_missing = False
        self._last_edge_ns: int | None = None
        self._mqtt_was_connected = False
        self._told_unreachable = False
        self._told_declination = False
        self.summary: dict[str, Any] = {}

    # -- events and status --------------------------------------------------------

    def event(self, source: str, what: str, detail: str = "") -> None:
        """Something the operator should see: logged, counted and kept in the status.

        Thread-safe: the recorder's thread reports its events here too.
        """
        entry = {"time": time.time(), "source": source, "event": what, "detail": detail}
        with self._events_lock:
            self.event_counts[what] = self.event_counts.get(what, 0) + 1
            self.events.append(entry)
        log.info("%s: %s %s", source, what, detail)

    def _recorder_event(self, status: dict[str, Any]) -> None:
        self.event("recorder", str(status.get("event", "recorder")), _brief(status))

    def _feed(self, name: str, data: bytes, arrival_ns: int) -> None:
        self.pipeline.feed(name, arrival_ns, data)

    def healthy(self, now_ns: int) -> bool:
        """Pet the watchdog?  While the pipeline processes IMU samples, or the IMU's
        session is reopening its port on schedule.

        A hung loop or a hung IMU session (an open or a write that never returns) is what
        a restart can cure.  An unplugged or silent IMU is not: the session already
        reopens it, and restarts would only cut the recording into unfinished files and,
        past systemd's start limit, stop the GPS and compass logging too.  That, a broken
        compass, a GPS without sky, a full disk or a broker outage make the status
        ``degraded``.  Without an IMU configured, any device's records count.
        """
        if (now_ns - self.started_ns) / 1e9 < STARTUP_GRACE_S:
            return True
        limit = self.config.daemon.healthy_imu_age_s * 1e9
        ports = self.pipeline.ports
        imus = [name for name, st in ports.items() if st.device.protocol == "rga300ca"]
        if imus:
            last = self.pipeline.last_imu_host_ns
            fresh = last is not None and now_ns - last <= limit
        else:
            imus = list(ports)
            fresh = any(
                st.last_record_ns is not None and now_ns - st.last_record_ns <= limit
                for st in ports.values()
            )
        return fresh or all(self.sessions[name].working() for name in imus if name in self.sessions)

    def degraded(self, now_ns: int) -> bool:
        """Something needs attention: a device silent, the recorder not recording."""
        if not self.healthy(now_ns):
            return True
        if (now_ns - self.started_ns) / 1e9 < STARTUP_GRACE_S:
            return False
        if self.config.recorder.enabled and self.recorder.stats.state != "recording":
            return True
        limit = self.config.daemon.healthy_imu_age_s * 1e9
        return any(
            st.last_record_ns is None or now_ns - st.last_record_ns > limit
            for st in self.pipeline.ports.values()
        )

    def status(self, now_ns: int) -> dict[str, object]:
        status = self.pipeline.status_dict(now_ns)
        sessions = {name: s.stats.as_dict() for name, s in self.sessions.items()}
        ports = status["ports"]
        assert isinstance(ports, dict)
        for name, port in ports.items():
            port["session"] = sessions.get(name)
        state = "degraded" if self.state == "running" and self.degraded(now_ns) else self.state
        status.update(
            state=state,
            recording=self.recorder.stats.recording,
            vehicle=self.config.daemon.vehicle,
            uptime_s=round((now_ns - self.started_ns) / 1e9, 1),
            pps={
                "source": self.config.pps.source,
                "missing": self._pps_missing,
                "session": self.pps_session.stats.as_dict(),
            },
            mqtt=None if self.mqtt is None else self.mqtt.as_dict(),
            **({} if self.foxglove is None else {"foxglove": self.foxglove.as_dict()}),
            recorder=self.recorder.stats.as_dict(),
            tasks=dict(self.supervisor.as_dict()),
            events=self._events_copy(),
            event_counts=self._counts_copy(),
        )
        return status

    def _events_copy(self) -> list[dict[str, object]]:
        with self._events_lock:
            return list(self.events)

    def _counts_copy(self) -> dict[str, int]:
        with self._events_lock:
            return dict(self.event_counts)

    def _one_line(self, status: Mapping[str, Any]) -> str:
        clock = status["clock"]
        ports = status["ports"]
        parts = [str(status["state"]), self._recording_words(), f"clock {clock['quality']}"]
        for name, port in ports.items():
            parts.append(f"{name} {sum(port['records'].values())}")
        filt = status["filter"]
        parts.append(f"poses {filt['poses']}")
        if self.mqtt is not None:
            parts.append("mqtt up" if self.mqtt.stats.connected else "mqtt down")
        return ", ".join(parts)

    def _recording_words(self) -> str:
        """ "recording" or "NOT RECORDING (why)", for the one-line status systemd shows."""
        stats = self.recorder.stats
        if stats.recording:
            return "recording" + (" (fallback)" if stats.on_fallback else "")
        if not self.config.recorder.enabled:
            return "recording disabled"
        why = f": {stats.last_error}" if stats.last_error else ""
        return f"NOT RECORDING ({stats.state}{why})"

    # -- tasks -------------------------------------------------------------------------

    async def _status_loop(self) -> None:
        interval = self.config.daemon.status_interval_s
        watchdog = self.notifier.watchdog_interval_s
        tick = min(interval, watchdog) if watchdog else interval
        next_status = 0.0
        while True:
            now_ns = self.monotonic_ns()
            self._watch_faults(now_ns)
            if self.healthy(now_ns):
                self.notifier.watchdog()
            if now_ns / 1e9 >= next_status:
                next_status = now_ns / 1e9 + interval
                status = self.status(now_ns)
                for out in self.pipeline.outputs:
                    out.on_status(status)
                self.notifier.status(self._one_line(status))
            await asyncio.sleep(tick)

    def _watch_faults(self, now_ns: int) -> None:
        if self.config.pps.source != "none":
            last = self._last_edge_ns
            missing = last is None or (now_ns - last) / 1e9 > self.config.pps.timeout_s
            started = (now_ns - self.started_ns) / 1e9 > self.config.pps.timeout_s
            if missing != self._pps_missing and (last is not None or started):
                self._pps_missing = missing
                self.event("pps", "pps-lost" if missing else "pps-restored")
        if self.mqtt is not None:
            stats = self.mqtt.stats
            if stats.connected != self._mqtt_was_connected:
                self._mqtt_was_connected = stats.connected
                self.event("mqtt", "broker-connected" if stats.connected else "broker-lost")
            elif not stats.connects and stats.failed_connects and not self._told_unreachable:
                self._told_unreachable = True  # never connected since the start: say so once
                self.event("mqtt", "broker-unreachable", stats.last_error or "")
        navigator = self.pipeline.navigator
        if navigator is not None and navigator.declination_error and not self._told_declination:
            self._told_declination = True  # the navigator asks its model once: one event
            self.event("filter", "no-declination", navigator.declination_error)

    def _on_edge(self, edge: PpsEdge) -> None:
        self._last_edge_ns = edge.host_ns
        self.pipeline.pps(edge)

    # -- life cycle --------------------------------------------------------------------

    def request_stop(self, why: str = "stop requested") -> None:
        if not self._stop.is_set():
            self.event("daemon", "stop", why)
            self._stop.set()

    def rotate(self) -> None:
        """SIGHUP: a new recording file and a reopened log file."""
        self.event("daemon", "sighup", "rotating the recording, reopening logs")
        self.notifier.reloading_logs()
        if self.logs is not None:
            self.logs.reopen()
        self.recorder.rotate()

    async def run(self) -> dict[str, Any]:
        loop = asyncio.get_running_loop()
        # The recorder's thread runs Python too: hand the GIL over after 1 ms instead of
        # the default 5 ms, so a reader callback never waits long for it (pose latency).
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        for sig, handler in (
            (signal.SIGTERM, lambda: self.request_stop("SIGTERM")),
            (signal.SIGINT, lambda: self.request_stop("SIGINT")),
            (signal.SIGHUP, self.rotate),
        ):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, handler)
        for name, session in self.sessions.items():
            self.supervisor.start(f"device:{name}", session.run)
        if self.config.pps.source != "none":
            self.supervisor.start("pps", self.pps_session.run)
        if self.mqtt is not None:
            self.supervisor.start("mqtt", self.mqtt.run)
        if self.foxglove is not None:
            self.foxglove.start()  # a port taken: fails the start, as a bad config does
        self.supervisor.start("status", self._status_loop)
        self.state = "running"
        memsnav_log = logging.getLogger("memsnav")
        log_handler = LogHandler(self.recorder)
        memsnav_log.addHandler(log_handler)  # the daemon's log on the recording's /log
        self.event(
            "daemon", "started", f"memsnav {software_version()}, {len(self.sessions)} devices"
        )
        self.notifier.ready(f"running: {', '.join(self.sessions) or 'no devices'}")
        try:
            await self._stop.wait()
        finally:
            memsnav_log.removeHandler(log_handler)
            await self._shutdown()
            for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                    loop.remove_signal_handler(sig)
        return self.summary

    async def _shutdown(self) -> None:
        self.state = "stopping"
        self.notifier.stopping()
        deadline = time.monotonic() + self.config.daemon.stop_timeout_s
        await self.supervisor.stop()
        now_ns = self.monotonic_ns()
        pipeline_summary = self.pipeline.close()
        if self.foxglove is not None:
            self.foxglove.close()
        final = self.status(now_ns)
        self.recorder.write_status(final)
        remaining = max(0.5, deadline - time.monotonic() - 1.5)
        recording = await asyncio.to_thread(self.recorder.close, remaining)
        if self.mqtt is not None and self.mqtt.stats.connects:
            left = max(0.2, min(1.5, deadline - time.monotonic()))
            await self.mqtt.say_offline("stopped", timeout_s=left)
        self.summary = {"pipeline": pipeline_summary, "recording": recording}
        log.info("stopped: %s", _brief(recording))


def _brief(status: Mapping[str, Any]) -> str:
    keep = ("event", "state", "current_file", "files", "items_written", "dropped", "errors", "path")
    return ", ".join(f"{k}={status[k]}" for k in keep if k in status)


async def run_daemon(
    config: Config, logs: LogSetup | None = None, magnetic_model: MagneticModel | None = None
) -> dict[str, Any]:
    return await Daemon(config, logs=logs, magnetic_model=magnetic_model).run()
