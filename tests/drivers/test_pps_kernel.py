"""Kernel PPS ABI: ioctl numbers and struct packing (no /dev/pps here, so the layouts
are checked against the values compiled from linux/pps.h, see protocols.md section 5.1)."""

from __future__ import annotations

import asyncio
import struct
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.pps import kernel
from drivers.pps.kernel import (
    ABI_64BIT,
    ABI_ARM32,
    ABI_COMPAT32,
    ABI_I386,
    PPS_TIME_INVALID,
    KInfo,
    KTime,
    edge_from_kinfo,
    host_abi,
    pack_fetch_request,
    pack_params,
    unpack_fetch_reply,
    unpack_params,
)


def test_ioctl_numbers_64bit_match_linux_header() -> None:
    # compiled from /usr/include/linux/pps.h on x86_64
    assert ABI_64BIT.getparams == 0x800870A1
    assert ABI_64BIT.setparams == 0x400870A2
    assert ABI_64BIT.getcap == 0x800870A3
    assert ABI_64BIT.fetch == 0xC00870A4


@pytest.mark.parametrize("abi", [ABI_ARM32, ABI_I386])
def test_ioctl_numbers_32bit_encode_a_4_byte_pointer(abi: kernel.PpsAbi) -> None:
    assert abi.getparams == 0x800470A1
    assert abi.setparams == 0x400470A2
    assert abi.getcap == 0x800470A3
    assert abi.fetch == 0xC00470A4


def test_struct_sizes() -> None:
    # sizeof(struct pps_fdata) 64 and pps_kparams 40 on x86_64 (gcc here); ARM EABI aligns
    # __s64 to 8 bytes, so the same padding; i386 is the header's packed *_compat layout (60).
    assert ABI_64BIT.fdata.size == 64
    assert ABI_ARM32.fdata.size == 64
    assert ABI_I386.fdata.size == 60
    assert ABI_64BIT.kparams.size == ABI_ARM32.kparams.size == ABI_I386.kparams.size == 40


def test_fetch_request_timeout_encoding() -> None:
    buf = pack_fetch_request(ABI_64BIT, 1_500_000_000)
    assert len(buf) == 64
    assert bytes(buf[:48]) == bytes(48)  # info zeroed
    assert struct.unpack_from("=qiI", buf, 48) == (1, 500_000_000, 0)  # timeout at offset 48
    forever = pack_fetch_request(ABI_64BIT, None)
    assert struct.unpack_from("=qiI", forever, 48) == (0, 0, PPS_TIME_INVALID)
    i386 = pack_fetch_request(ABI_I386, 2_000_000_000)
    assert struct.unpack_from("=qiI", i386, 44) == (2, 0, 0)  # no padding after current_mode


def test_fetch_reply_field_offsets() -> None:
    raw = bytearray(64)
    struct.pack_into("=II", raw, 0, 41, 40)
    struct.pack_into("=qiI", raw, 8, 1_765_000_000, 123_456_789, 0)  # assert_tu
    struct.pack_into("=qiI", raw, 24, 1_764_999_999, 900_000_000, 0)  # clear_tu
    struct.pack_into("=i", raw, 40, 0x1133)
    info = unpack_fetch_reply(ABI_64BIT, raw)
    assert info == KInfo(
        41, 40, KTime(1_765_000_000, 123_456_789), KTime(1_764_999_999, 900_000_000), 0x1133
    )
    assert info.assert_tu.ns == 1_765_000_000_123_456_789


@given(
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**40),
    st.integers(0, 999_999_999),
    st.integers(0, 2**40),
    st.integers(0, 999_999_999),
    st.integers(0, 0xFFFF),
)
def test_fetch_reply_round_trip_every_abi(  # noqa: PLR0917 (one argument per field)
    aseq: int, cseq: int, asec: int, ansec: int, csec: int, cnsec: int, mode: int
) -> None:
    for abi in (ABI_64BIT, ABI_ARM32, ABI_I386):
        buf = abi.fdata.pack(aseq, cseq, asec, ansec, 0, csec, cnsec, 0, mode, 0, 0, 0)
        info = unpack_fetch_reply(abi, buf)
        assert (info.assert_sequence, info.clear_sequence) == (aseq, cseq)
        assert info.assert_tu == KTime(asec, ansec)
        assert info.clear_tu == KTime(csec, cnsec)
        assert info.current_mode == mode


def test_params_packing() -> None:
    mode = kernel.PPS_CAPTUREASSERT | kernel.PPS_TSFMT_TSPEC
    buf = pack_params(ABI_64BIT, mode, assert_off_ns=1_250_000)
    assert len(buf) == 40
    assert struct.unpack("=iiqiIqiI", buf) == (1, mode, 0, 1_250_000, 0, 0, 0, 0)
    assert unpack_params(ABI_64BIT, buf) == (1, mode)


def test_host_abi_selection() -> None:
    assert host_abi("x86_64", 8) is ABI_64BIT
    assert host_abi("aarch64", 8) is ABI_64BIT
    assert host_abi("armv7l", 4) is ABI_ARM32
    assert host_abi("i686", 4) is ABI_I386
    # a 32-bit process on a 64-bit kernel: the kernel's packed pps_fdata_compat (the
    # timeout at 44, not 48: at 48 a 1.5 s timeout read as 2**32 s)
    for kernel_machine in ("aarch64", "armv8l", "x86_64"):
        abi = host_abi(kernel_machine, 4)
        assert abi is ABI_COMPAT32 and abi.fdata.size == 60
        packed = pack_fetch_request(abi, 1_500_000_000)
        assert struct.unpack_from("=qiI", packed, 44) == (1, 500_000_000, 0)
    with pytest.raises(OSError):
        host_abi("mips", 4)
    assert host_abi().fdata.size == 64  # this machine is 64-bit


def test_realtime_stamp_moves_to_monotonic_scale() -> None:
    offset = kernel.clock_offset_ns()
    now_mono = time.monotonic_ns()
    assert abs(kernel.realtime_to_monotonic(time.time_ns(), offset) - now_mono) < 50_000_000
    info = KInfo(7, 6, KTime(100, 5), KTime(99, 0), 0)
    edge = edge_from_kinfo(info, 6, offset_ns=40_000_000_000, source="kernel:/dev/pps0")
    assert edge is not None
    assert edge.sequence == 7
    assert edge.realtime_ns == 100_000_000_005
    assert edge.host_ns == 60_000_000_005
    assert edge.source == "kernel:/dev/pps0"


def test_no_new_edge_in_fetch_reply() -> None:
    same = KInfo(7, 7, KTime(100, 0), KTime(100, 5), 0)
    assert edge_from_kinfo(same, 7, 0, "k") is None  # assert sequence unchanged
    invalid = KInfo(8, 7, KTime(0, 0, PPS_TIME_INVALID), KTime(0, 0), 0)
    assert edge_from_kinfo(invalid, 7, 0, "k") is None
    nothing_yet = KInfo(0, 0, KTime(0, 0), KTime(0, 0), 0)
    assert edge_from_kinfo(nothing_yet, None, 0, "k") is None


def test_missing_device_fails_clearly(tmp_path: object) -> None:
    with pytest.raises(FileNotFoundError):
        kernel.KernelPpsSource(f"{tmp_path}/pps9")


def test_fetch_on_a_non_pps_device_surfaces_the_error() -> None:
    # /dev/null is a real device without the PPS ioctls: the real ioctl path fails (ENOTTY)
    # and the error reaches the async consumer instead of being swallowed by the thread
    async def main() -> None:
        source = kernel.KernelPpsSource("/dev/null")
        with pytest.raises(OSError):
            await asyncio.wait_for(anext(source), 5)
        await source.close()

    asyncio.run(main())
