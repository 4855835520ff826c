"""The seeded fault schedule of a soak run.

Faults are placed one per slot of ``SLOT_S`` wall seconds (never two at once,
so each one's effect can be told apart in the status and the counts), after a
warm-up and before the final SIGKILL.  Every kind appears at least once when
there are enough slots; the rest of the slots are drawn at random.  Times and
durations are wall seconds from the start of playing: reconnect back-offs,
the PPS timeout and the status interval are wall-clock behaviours whatever
the pace.  The host clock step is the exception: it lives in the simulator's
clock model (:class:`replay.sim.clock.HostClock`), so it is placed in
simulated time when the streams are built.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

KINDS = (
    "unplug",  # a device's port closed, reopened after a while (USB adapter pulled)
    "garbage",  # a burst of random bytes between two messages
    "wrong-baud",  # for a while, bursts of the port's own bytes as a wrong-baud reader sees them
    "pps-loss",  # the PPS line stops, then comes back
    "gps-outage",  # the receiver reports no fix for a while
    "broker",  # mosquitto killed, restarted on the same port
    "clock-step",  # the host clock jumps forward (VM pause, suspend)
    "sighup",  # logrotate: a new recording file
)
DEVICES = ("imu", "gps", "compass")
WARMUP_S = 12.0  # the daemon settles (clock, filter) before the first fault
SLOT_S = 9.0  # one fault per slot; the longest lasts 6 s, so >= 3 s of calm between
TAIL_S = 8.0  # calm before the final SIGKILL
WRONG_BAUDS = (4800, 9600, 19200, 38400, 57600, 115200)


@dataclass(frozen=True, slots=True)
class Fault:
    kind: str
    start_s: float  # wall seconds after playing began
    duration_s: float = 0.0  # 0: instantaneous
    device: str = ""
    nbytes: int = 0  # garbage / wrong-baud burst size
    rx_baud: int = 0  # wrong-baud: the baud rate the reader is (wrongly) set to
    step_s: float = 0.0  # clock-step: host clock jump as the daemon sees it (x speed simulated)

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


def kill_at_s(wall_s: float) -> float:
    """When the final SIGKILL comes: while the devices are still streaming."""
    return wall_s - 2.0


def make_schedule(wall_s: float, seed: int, bauds: dict[str, int]) -> list[Fault]:
    """Faults for a run of ``wall_s`` wall seconds of playing; ``bauds``: each port's rate."""
    rng = random.Random(f"soak:{seed}")
    slots = max(0, int((kill_at_s(wall_s) - TAIL_S - WARMUP_S) // SLOT_S))
    kinds = list(KINDS[:slots])
    kinds += [rng.choice(KINDS) for _ in range(slots - len(kinds))]
    rng.shuffle(kinds)
    faults = []
    for i, kind in enumerate(kinds):
        start = WARMUP_S + i * SLOT_S + rng.uniform(0.0, 1.0)
        device = rng.choice(DEVICES)
        if kind == "unplug":
            faults.append(Fault(kind, start, rng.uniform(1.0, 3.0), device))
        elif kind == "garbage":
            faults.append(Fault(kind, start, device=device, nbytes=rng.randint(50, 2000)))
        elif kind == "wrong-baud":
            rx = rng.choice([b for b in WRONG_BAUDS if b != bauds[device]])
            faults.append(
                Fault(kind, start, rng.uniform(3.0, 6.0), device, rng.randint(64, 512), rx)
            )
        elif kind == "pps-loss":
            faults.append(Fault(kind, start, rng.uniform(3.0, 6.0)))
        elif kind == "gps-outage":
            faults.append(Fault(kind, start, rng.uniform(3.0, 6.0), "gps"))
        elif kind == "broker":
            faults.append(Fault(kind, start, rng.uniform(2.0, 5.0)))
        elif kind == "clock-step":
            faults.append(Fault(kind, start, 3.0, step_s=rng.uniform(0.8, 1.5)))
        else:
            faults.append(Fault(kind, start, 1.5))
    return faults
