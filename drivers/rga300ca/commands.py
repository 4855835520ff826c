"""Commands to an RGA300CA-class unit (ASCII, single byte, case-sensitive).

DMU command set (VG700M manual section 3.5 / App. C) as used by VRPN for the
RGA300CA; replies are framed by the framer in the same byte stream.
"""

from __future__ import annotations

POLL = b"G"  # request one data packet (also leaves continuous mode)
CONTINUOUS = b"C"  # stream packets (rate UNCONFIRMED for the RGA)
POLLED_MODE = b"P"  # stop streaming; one packet per G, no reply
PING = b"R"  # reset to a known state / ping -> "H"
SCALED_MODE = b"c"  # scaled-sensor (engineering units) mode -> "C"
SERIAL_NUMBER = b"S"  # -> FF, U32 serial, checksum
VERSION = b"v"  # -> ASCII version text up to '$' (VRPN; UNCONFIRMED elsewhere)

# what each command is answered with (DeviceReply.kind); None: no reply
REPLY_TO: dict[bytes, str | None] = {
    POLL: None,  # a data packet
    CONTINUOUS: None,
    POLLED_MODE: None,
    PING: "ping",
    SCALED_MODE: "scaled-mode",
    SERIAL_NUMBER: "serial",
    VERSION: "version",
}

ZERO_BIAS_REPLY = "bias-zeroed"
ZERO_BIAS_TIMEOUT_S = 120.0  # VRPN waits this long for "Z"
ZERO_BIAS_SAMPLES_PER_COUNT = 100  # VRPN: x = samples / 100 (the DMU-VG driver uses 10)


def zero_bias(samples: int, samples_per_count: int = ZERO_BIAS_SAMPLES_PER_COUNT) -> bytes:
    """``z<x>``: average ``samples`` still samples into the rate bias -> "Z".

    The unit must not move.  VRPN sends x = samples / 100 for 100..25,500
    samples and says it takes 3-4 ms per sample.  On a VG700M x = 0 ERASES
    the stored biases, so x = 0 is refused here.
    """
    x = samples // samples_per_count
    if not 1 <= x <= 255:
        raise ValueError(
            f"zero_bias: {samples} samples gives x={x}; need 1..255 "
            f"({samples_per_count}..{255 * samples_per_count} samples)"
        )
    return b"z" + bytes([x])


# Identify the unit as VRPN's reset does: stop streaming, then (after
# flushing the port input and calling framer.resync()) ping, serial, version.
STOP = POLLED_MODE
IDENTIFY = PING + SERIAL_NUMBER + VERSION
# Start streaming scaled data
START_CONTINUOUS = CONTINUOUS
