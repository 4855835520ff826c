"""``memsnav replay A.mcap B.mcap ... --output-dir DIR``: many replays as one batch.

Each recording is replayed (replay.runner.replay, at full speed) into ``DIR/<its
name>`` by a job of a replay.batch cluster; inputs and the directory may be fsspec
URLs.  A replay is deterministic, so each output is byte for byte the file that
``memsnav replay A.mcap -o DIR/A.mcap`` writes on one machine.  One recording that
fails is reported and the others go on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from drivers.tables import ConfigError
from replay import batch
from replay.runner import recording_config, replay


@dataclass(frozen=True, slots=True)
class ReplayJob:
    input: str  # a path or URL the workers can read
    output: str  # the same, to write
    config_path: str | None  # None: the recording's own config
    decoded: bool


def outputs_for(inputs: Sequence[str], output_dir: str) -> list[str]:
    """``output_dir/<name>`` of each input; ValueError when two inputs share a name
    (the second would write over the first's output)."""
    seen: dict[str, str] = {}
    for given in inputs:
        name = batch.name_of(given)
        if name in seen:
            raise ValueError(f"{seen[name]} and {given} have the same name: one output each")
        seen[name] = given
    return [batch.join(output_dir, batch.name_of(given)) for given in inputs]


def replay_job(job: ReplayJob) -> dict[str, Any]:
    """One replay; its summary (as ``memsnav replay`` prints it), or ``{"error": ...}``."""
    try:
        with (
            batch.local_input(job.input) as input_path,
            batch.local_output(job.output) as output_path,
        ):
            config_path = None if job.config_path is None else Path(job.config_path)
            config = recording_config(input_path, config_path)
            # the output records where its config came from: the input as given (a URL),
            # not the worker's local copy, so every worker writes the same bytes
            given = config.source.replace(str(input_path), job.input, 1)
            config = dataclasses.replace(config, source=given)
            if not job.decoded and not config.devices:
                raise ValueError(
                    "no recorded config naming its devices: pass --config, or --decoded"
                )
            summary = replay(input_path, output_path, config, decoded=job.decoded)
    except (ValueError, ConfigError, OSError) as exc:
        return {"input": job.input, "output": job.output, "error": str(exc)}
    report = summary.as_dict()
    report["input"], report["output"] = job.input, job.output
    return report


def replay_all(
    jobs: Sequence[ReplayJob], where: batch.Where, progress: TextIO | None
) -> Iterator[dict[str, Any]]:
    """The jobs' reports in their order, each as soon as it and those before it are in."""
    with (
        batch.Batch(where, len(jobs)) as runner,
        batch.Progress("replay", "replayed", len(jobs), progress) as shown,
    ):
        handles = [runner.submit(replay_job, job) for job in jobs]
        yield from runner.in_order(handles, shown)
