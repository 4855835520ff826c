"""Linux kernel PPS (RFC 2783) on ``/dev/ppsN``: PPS_FETCH, struct layouts, ioctl numbers.

Facts from ``linux/pps.h`` (uapi)::

    struct pps_ktime   { __s64 sec; __s32 nsec; __u32 flags; };             16 B
    struct pps_kinfo   { __u32 assert_sequence; __u32 clear_sequence;
                         struct pps_ktime assert_tu; struct pps_ktime clear_tu;
                         int current_mode; };
    struct pps_kparams { int api_version; int mode;
                         struct pps_ktime assert_off_tu; struct pps_ktime clear_off_tu; };
    struct pps_fdata   { struct pps_kinfo info; struct pps_ktime timeout; };

    PPS_GETPARAMS _IOR ('p', 0xa1, struct pps_kparams *)
    PPS_SETPARAMS _IOW ('p', 0xa2, struct pps_kparams *)
    PPS_GETCAP    _IOR ('p', 0xa3, int *)
    PPS_FETCH     _IOWR('p', 0xa4, struct pps_fdata *)

The size encoded in the ioctl numbers is ``sizeof(pointer)`` (the header
passes pointer types), so 64-bit and 32-bit kernels use different numbers.
The struct padding differs too: where ``__s64`` is 8-byte aligned (x86_64,
aarch64, and 32-bit ARM EABI) ``pps_kinfo`` ends with 4 bytes of padding
(48 B, ``pps_fdata`` 64 B); on i386 ``__s64`` is 4-byte aligned and there is
none (44 B / 60 B, the header's ``*_compat`` structs).

The kernel stamps edges on ``CLOCK_REALTIME``; :func:`realtime_to_monotonic`
moves them onto the host ``CLOCK_MONOTONIC`` scale the rest of memsnav uses,
with the offset between the two clocks sampled right after each fetch.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import platform
import struct
import time
from dataclasses import dataclass

from drivers.pps.source import ThreadedPpsSource
from drivers.records import PpsEdge

# --- linux/pps.h constants --------------------------------------------------
PPS_TIME_INVALID = 1 << 0
PPS_CAPTUREASSERT = 0x01
PPS_CAPTURECLEAR = 0x02
PPS_CAPTUREBOTH = 0x03
PPS_OFFSETASSERT = 0x10
PPS_OFFSETCLEAR = 0x20
PPS_ECHOASSERT = 0x40
PPS_ECHOCLEAR = 0x80
PPS_CANWAIT = 0x100
PPS_CANPOLL = 0x200
PPS_TSFMT_TSPEC = 0x1000
PPS_TSFMT_NTPFP = 0x2000
PPS_API_VERS = 1

# --- asm-generic/ioctl.h (x86, ARM; not PowerPC/MIPS/SPARC/Alpha) ------------
_IOC_NRBITS, _IOC_TYPEBITS, _IOC_SIZEBITS = 8, 8, 14
_IOC_NRSHIFT = 0
_IOC_TYPESHIFT = _IOC_NRSHIFT + _IOC_NRBITS
_IOC_SIZESHIFT = _IOC_TYPESHIFT + _IOC_TYPEBITS
_IOC_DIRSHIFT = _IOC_SIZESHIFT + _IOC_SIZEBITS
_IOC_WRITE, _IOC_READ = 1, 2


def ioc(direction: int, kind: str, nr: int, size: int) -> int:
    """The kernel's ``_IOC(dir, type, nr, size)``."""
    return (
        (direction << _IOC_DIRSHIFT)
        | (size << _IOC_SIZESHIFT)
        | (ord(kind) << _IOC_TYPESHIFT)
        | (nr << _IOC_NRSHIFT)
    )


@dataclass(frozen=True, slots=True)
class PpsAbi:
    """Struct packing and ioctl numbers of one kernel ABI."""

    name: str
    pointer_size: int
    fdata: struct.Struct  # pps_fdata = pps_kinfo + timeout pps_ktime
    kparams: struct.Struct

    @property
    def getparams(self) -> int:
        return ioc(_IOC_READ, "p", 0xA1, self.pointer_size)

    @property
    def setparams(self) -> int:
        return ioc(_IOC_WRITE, "p", 0xA2, self.pointer_size)

    @property
    def getcap(self) -> int:
        return ioc(_IOC_READ, "p", 0xA3, self.pointer_size)

    @property
    def fetch(self) -> int:
        return ioc(_IOC_READ | _IOC_WRITE, "p", 0xA4, self.pointer_size)


# pps_ktime = q i I; "=" means no implicit padding, so every pad is written out.
_KTIME = "qiI"
_FDATA_ALIGNED8 = struct.Struct("=II" + _KTIME + _KTIME + "i4x" + _KTIME)  # kinfo 44 -> 48
_FDATA_PACKED4 = struct.Struct("=II" + _KTIME + _KTIME + "i" + _KTIME)
_KPARAMS = struct.Struct("=ii" + _KTIME + _KTIME)  # 40 B everywhere: no padding needed

ABI_64BIT = PpsAbi("64-bit (x86_64, aarch64)", 8, _FDATA_ALIGNED8, _KPARAMS)
ABI_ARM32 = PpsAbi("32-bit ARM EABI on a 32-bit kernel (armv7l)", 4, _FDATA_ALIGNED8, _KPARAMS)
ABI_I386 = PpsAbi("i386 (4-byte aligned __s64)", 4, _FDATA_PACKED4, _KPARAMS)
# A 32-bit process on a 64-bit kernel goes through the kernel's compat ioctl, which reads
# struct pps_fdata_compat: pps_ktime_compat is packed, aligned(4), so 60 bytes with the
# timeout at 44 whatever the userland's own alignment (32-bit Raspberry Pi OS on its
# 64-bit kernel, uname "aarch64"; linux32, "armv8l").
ABI_COMPAT32 = PpsAbi("32-bit process on a 64-bit kernel (compat)", 4, _FDATA_PACKED4, _KPARAMS)
_KERNELS_64 = ("aarch64", "arm64", "armv8l", "x86_64")


def host_abi(machine: str | None = None, pointer_size: int | None = None) -> PpsAbi:
    """The ABI of this interpreter against this kernel (``machine`` is the kernel's,
    from uname: a 32-bit userland on a 64-bit kernel takes the compat layout)."""
    machine = (machine or platform.machine()).lower()
    pointer_size = pointer_size or struct.calcsize("P")
    if pointer_size == 8:
        return ABI_64BIT
    if machine in _KERNELS_64:
        return ABI_COMPAT32
    if machine.startswith("arm"):
        return ABI_ARM32
    if machine in {"i386", "i486", "i586", "i686", "x86"}:
        return ABI_I386
    raise OSError(errno.ENOSYS, f"PPS ioctl layout for 32-bit {machine!r} is not known")


@dataclass(frozen=True, slots=True)
class KTime:
    sec: int
    nsec: int
    flags: int = 0

    @property
    def ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nsec


@dataclass(frozen=True, slots=True)
class KInfo:
    """What PPS_FETCH returns."""

    assert_sequence: int
    clear_sequence: int
    assert_tu: KTime
    clear_tu: KTime
    current_mode: int


def pack_fetch_request(abi: PpsAbi, timeout_ns: int | None) -> bytearray:
    """A ``pps_fdata`` with zero info and the timeout (None: wait for ever)."""
    if timeout_ns is None:
        timeout = (0, 0, PPS_TIME_INVALID)
    else:
        timeout = (timeout_ns // 1_000_000_000, timeout_ns % 1_000_000_000, 0)
    return bytearray(abi.fdata.pack(0, 0, 0, 0, 0, 0, 0, 0, 0, *timeout))


def unpack_fetch_reply(abi: PpsAbi, buf: bytes | bytearray) -> KInfo:
    aseq, cseq, a_s, a_ns, a_f, c_s, c_ns, c_f, mode, _t_s, _t_ns, _t_f = abi.fdata.unpack(buf)
    return KInfo(aseq, cseq, KTime(a_s, a_ns, a_f), KTime(c_s, c_ns, c_f), mode)


def pack_params(abi: PpsAbi, mode: int, assert_off_ns: int = 0, clear_off_ns: int = 0) -> bytes:
    def ktime(ns: int) -> tuple[int, int, int]:
        sec, nsec = divmod(ns, 1_000_000_000)
        return sec, nsec, 0

    return abi.kparams.pack(PPS_API_VERS, mode, *ktime(assert_off_ns), *ktime(clear_off_ns))


def unpack_params(abi: PpsAbi, buf: bytes | bytearray) -> tuple[int, int]:
    """(api_version, mode) of a ``pps_kparams``."""
    api_version, mode, *_ = abi.kparams.unpack(buf)
    return api_version, mode


def clock_offset_ns() -> int:
    """CLOCK_REALTIME - CLOCK_MONOTONIC, sampled between two monotonic reads."""
    before = time.monotonic_ns()
    realtime = time.time_ns()
    after = time.monotonic_ns()
    return realtime - (before + after) // 2


def realtime_to_monotonic(realtime_ns: int, offset_ns: int) -> int:
    """A CLOCK_REALTIME stamp on the CLOCK_MONOTONIC scale, given ``clock_offset_ns()``."""
    return realtime_ns - offset_ns


class KernelPps:
    """Blocking access to one ``/dev/ppsN`` (use :class:`KernelPpsSource` from asyncio)."""

    def __init__(self, path: str, abi: PpsAbi | None = None) -> None:
        self.path = path
        self.abi = abi or host_abi()
        self.fd = os.open(path, os.O_RDWR)

    def capabilities(self) -> int:
        buf = bytearray(4)
        fcntl.ioctl(self.fd, self.abi.getcap, buf, True)
        return int(struct.unpack("=i", buf)[0])

    def get_params(self) -> tuple[int, int]:
        buf = bytearray(self.abi.kparams.size)
        fcntl.ioctl(self.fd, self.abi.getparams, buf, True)
        return unpack_params(self.abi, buf)

    def set_mode(self, mode: int) -> None:
        """Select edges/format (needs CAP_SYS_TIME); e.g. CAPTUREASSERT|TSFMT_TSPEC."""
        buf = bytearray(pack_params(self.abi, mode))
        fcntl.ioctl(self.fd, self.abi.setparams, buf, True)

    def fetch(self, timeout_ns: int | None) -> KInfo | None:
        """Wait for the next event (or return the latest with timeout 0); None on timeout."""
        buf = pack_fetch_request(self.abi, timeout_ns)
        try:
            fcntl.ioctl(self.fd, self.abi.fetch, buf, True)  # 64-byte buffer: GIL released
        except OSError as exc:
            if exc.errno in (errno.ETIMEDOUT, errno.EINTR):
                return None
            raise
        return unpack_fetch_reply(self.abi, buf)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)


class KernelPpsSource(ThreadedPpsSource):
    """Assert edges of ``/dev/ppsN`` as PpsEdge, on the monotonic scale.

    A fetch waits at most ``wait_ns`` so that ``close()`` is noticed; an
    unchanged ``assert_sequence`` (timeout, or a clear edge only) yields
    nothing.
    """

    def __init__(self, path: str, abi: PpsAbi | None = None, wait_ns: int = 1_500_000_000):
        super().__init__()
        self._pps = KernelPps(path, abi)
        self._wait_ns = wait_ns
        self._last_sequence: int | None = None
        self.source_name = f"kernel:{path}"

    def wait_edge(self) -> PpsEdge | None:
        info = self._pps.fetch(self._wait_ns)
        offset = clock_offset_ns()  # right after the fetch: the clocks barely moved apart
        if info is None:
            return None
        edge = edge_from_kinfo(info, self._last_sequence, offset, self.source_name)
        if edge is not None:
            self._last_sequence = edge.sequence
        return edge

    def release(self) -> None:
        self._pps.close()


def edge_from_kinfo(
    info: KInfo, last_sequence: int | None, offset_ns: int, source: str
) -> PpsEdge | None:
    """The new assert edge in a fetch reply, or None when there is none."""
    if info.assert_sequence == last_sequence or info.assert_tu.flags & PPS_TIME_INVALID:
        return None
    if info.assert_sequence == 0 and info.assert_tu.ns == 0:
        return None  # no assert captured since the source was registered
    realtime = info.assert_tu.ns
    return PpsEdge(
        host_ns=realtime_to_monotonic(realtime, offset_ns),
        sequence=info.assert_sequence,
        source=source,
        realtime_ns=realtime,
    )
