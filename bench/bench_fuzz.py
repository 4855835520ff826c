"""Fuzz every registered framer+decoder (and the daemon's config loader): zero uncaught exceptions.

Seeded and reproducible.  Each framer gets ``--per-target`` inputs (default
100,000), a mix of:

* random bytes of random length;
* valid streams from the protocol's own encoder, then mutated: bit flips,
  bytes inserted / deleted / overwritten, truncated, duplicated, spliced with
  another protocol's stream;
* valid streams cut into random chunks (framers must not care where reads end).

Each input is fed in chunks, then ``flush``, and every frame is decoded
(plus the decoder's ``flush``).  For the config loader
(``daemon.config.parse_config``, when it exists; ``--config-inputs``, default
20,000, as one full parse builds every driver) inputs are mutations of the
shipped example file and random text; ``ConfigError`` is its documented
answer, anything else is a crash.  A crashing input is written to
``tests/drivers/fuzz_corpus/`` (replayed by ``tests/drivers/test_fuzz_short.py``)
and the run fails.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import random
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bench.report import write_section
from drivers import registry

REPO = Path(__file__).resolve().parent.parent
CORPUS = REPO / "tests" / "drivers" / "fuzz_corpus"
EXAMPLE_CONFIG = REPO / "systemd" / "memsnav.example.toml"


@dataclass
class Outcome:
    target: str
    inputs: int = 0
    crashes: list[str] = field(default_factory=list)  # saved file names
    frames: int = 0
    seconds: float = 0.0


RENEW_EVERY = 200  # inputs between fresh framer/decoder pairs (building one parses options)


class Session:
    """A framer and decoder of one protocol, flushed after every input, renewed now and then."""

    def __init__(self, protocol: str) -> None:
        self.protocol = protocol
        self.uses = RENEW_EVERY

    def feed(self, data: bytes, cuts: list[int]) -> int:
        """One input through framer and decoder, as the daemon would; returns frames seen."""
        if self.uses >= RENEW_EVERY:
            self.framer = registry.make_framer(self.protocol)
            self.decoder = registry.make_decoder(self.protocol)
            self.uses = 0
        self.uses += 1
        framer, decoder = self.framer, self.decoder
        frames = []
        last = 0
        for cut in [*sorted(cuts), len(data)]:
            frames += framer.feed(data[last:cut], cut)
            last = cut
        frames += framer.flush()
        for frame in frames:
            list(decoder.decode(frame))
        flush = getattr(decoder, "flush", None)
        if flush is not None:
            flush()
        return len(frames)


def feed_framer(protocol: str, data: bytes, cuts: list[int]) -> int:
    """One input through a fresh framer and decoder (for replaying saved inputs)."""
    session = Session(protocol)
    return session.feed(data, cuts)


def valid_streams() -> dict[str, bytes]:
    from bench.bench_decode import STREAMS

    return {p: STREAMS[p](12) for p in registry.PROTOCOLS}


def mutate(rng: random.Random, data: bytes, others: list[bytes]) -> bytes:
    buf = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        op = rng.randrange(7)
        at = rng.randrange(len(buf) + 1)
        if op == 0 and buf:  # flip a bit
            i = rng.randrange(len(buf))
            buf[i] ^= 1 << rng.randrange(8)
        elif op == 1:  # insert random bytes
            buf[at:at] = rng.randbytes(rng.randint(1, 16))
        elif op == 2 and buf:  # delete a run
            del buf[at : at + rng.randint(1, 16)]
        elif op == 3 and buf:  # overwrite with a "magic" byte
            i = rng.randrange(len(buf))
            buf[i] = rng.choice(b"$*,\r\n\x00\xff\xa0\xa2\xb0\xb3\xaa\x55.-")
        elif op == 4:  # truncate
            del buf[at:]
        elif op == 5 and buf:  # duplicate a slice
            j = rng.randrange(len(buf))
            buf[at:at] = buf[j : j + rng.randint(1, 64)]
        elif op == 6 and others:  # splice in another protocol's bytes
            other = rng.choice(others)
            j = rng.randrange(len(other) + 1)
            buf[at:at] = other[j : j + rng.randint(1, 200)]
    return bytes(buf)


def save_crash(corpus: Path, target: str, data: bytes, suffix: str = ".bin") -> str:
    corpus.mkdir(parents=True, exist_ok=True)
    name = f"{target}-{hashlib.sha256(data).hexdigest()[:16]}{suffix}"
    (corpus / name).write_bytes(data)
    return name


def fuzz_framer(
    protocol: str, count: int, seed: int, streams: dict[str, bytes], corpus: Path = CORPUS
) -> Outcome:
    rng = random.Random(f"{seed}:{protocol}")
    own = streams[protocol]
    others = [s for p, s in streams.items() if p != protocol]
    out = Outcome(f"framer:{protocol}")
    session = Session(protocol)
    t0 = time.perf_counter()
    for i in range(count):
        kind = i % 4
        if kind == 0:
            data = rng.randbytes(rng.randint(0, 300))
        elif kind == 3:
            start = rng.randrange(len(own))
            data = own[start : start + rng.randint(1, 600)]
        else:
            start = rng.randrange(len(own))
            data = mutate(rng, own[start : start + rng.randint(1, 600)], others)
        cuts = [rng.randrange(len(data) + 1) for _ in range(rng.randint(0, 4))]
        try:
            out.frames += session.feed(data, cuts)
        except Exception:
            out.crashes.append(save_crash(corpus, protocol, data))
            traceback.print_exc()
            session = Session(protocol)
        out.inputs += 1
    out.seconds = time.perf_counter() - t0
    return out


def config_loader() -> Callable[[str], object] | None:
    try:
        module = importlib.import_module("daemon.config")
    except ImportError:
        return None
    parse: Callable[[str], object] | None = getattr(module, "parse_config", None)
    return parse


def fuzz_config(count: int, seed: int, corpus: Path = CORPUS) -> Outcome | None:
    parse = config_loader()
    if parse is None or not EXAMPLE_CONFIG.exists():
        return None
    from drivers.tables import ConfigError

    rng = random.Random(f"{seed}:config")
    example = EXAMPLE_CONFIG.read_bytes()
    lines = example.splitlines(keepends=True)
    out = Outcome("config-loader")
    t0 = time.perf_counter()
    for i in range(count):
        if i % 5 == 0:
            data = rng.randbytes(rng.randint(0, 200))
        elif i % 5 == 1:  # shuffle / drop / repeat whole lines: structural damage
            picked = [rng.choice(lines) for _ in range(rng.randint(1, len(lines)))]
            data = b"".join(picked)
        else:
            data = mutate(rng, example, [])
        text = data.decode("utf-8", "replace")
        try:
            parse(text)
        except ConfigError:
            pass  # the documented answer to a bad file
        except Exception:
            out.crashes.append(save_crash(corpus, "config", data, ".toml"))
            traceback.print_exc()
        out.inputs += 1
    out.seconds = time.perf_counter() - t0
    return out


def run(
    per_target: int, seed: int, config_count: int | None = None, corpus: Path = CORPUS
) -> list[Outcome]:
    streams = valid_streams()
    outcomes = [fuzz_framer(p, per_target, seed, streams, corpus) for p in registry.PROTOCOLS]
    config = fuzz_config(per_target if config_count is None else config_count, seed, corpus)
    if config is not None:
        outcomes.append(config)
    return outcomes


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench fuzz", description=__doc__)
    parser.add_argument("--per-target", type=int, default=100_000, help="inputs per framer")
    parser.add_argument(
        "--total", type=int, default=None,
        help="framer inputs in all, split evenly over the framers (overrides --per-target)",
    )  # fmt: skip
    parser.add_argument(
        "--config-inputs", type=int, default=20_000,
        help="inputs for the config loader (a full parse builds every driver: ~15 ms)",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=20260101)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args(argv)
    framers = len(registry.PROTOCOLS)
    per_target = args.per_target if args.total is None else -(-args.total // framers)
    outcomes = run(per_target, args.seed, args.config_inputs)
    total = sum(o.inputs for o in outcomes)
    crashes = sum(len(o.crashes) for o in outcomes)
    rows = [
        f"| {o.target} | {o.inputs:,} | {o.frames:,} | {len(o.crashes)} | "
        f"{o.inputs / o.seconds:,.0f} |"
        for o in outcomes
    ]
    md = "\n".join(
        [
            "## Fuzzing (`python -m bench fuzz`)",
            "",
            f"Seed {args.seed}; random bytes, mutated encoder output (bit flips, inserts, "
            "deletes, magic bytes, truncation, duplication, splices of other protocols) and "
            "randomly chunked valid streams, each fed in random chunks, flushed and decoded. "
            "The config loader gets mutated copies of `systemd/memsnav.example.toml`; "
            "`ConfigError` is its expected answer. Crash inputs would be saved under "
            "`tests/drivers/fuzz_corpus/`.",
            "",
            "| target | inputs | frames found | uncaught exceptions | inputs/s |",
            "|---|---:|---:|---:|---:|",
            *rows,
            "",
            f"**Total: {total:,} inputs, {crashes} uncaught exceptions.**",
        ]
    )
    print(md)
    if not args.no_write:
        write_section("fuzz", md)
    return 1 if crashes else 0
