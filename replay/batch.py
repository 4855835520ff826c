"""Batches of independent jobs on dask.distributed, from one laptop to a cluster.

``memsnav evaluate``, the batch form of ``memsnav replay`` and ``memsnav simulate
--runs`` hand their jobs to :class:`Batch`:

- ``Where(scheduler="tcp://HOST:8786")``: an existing Dask cluster (``dask scheduler``
  and ``dask worker`` on the machines, or any Dask deployment);
- ``Where(workers=N)`` (the default, N = cores): a ``LocalCluster`` of N worker
  processes started for the batch and stopped after it (no server to start);
- ``Where(workers=1)``: the jobs run here, in this process, one after the other (the
  reference a cluster's results are compared with: they are the same, bit for bit).

A job is a module-level function and picklable arguments; a job's argument may be the
handle of an earlier job (Dask moves that result to the worker that needs it).  Inputs
and outputs may be local paths or fsspec URLs (``file://``, ``s3://``, ...): a worker
reads an input through :func:`local_input` and writes an output through
:func:`local_output`, so the readers and writers stay file-based.  ``memory://`` lives
in one process: only ``workers=1`` sees it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

import fsspec

NO_PROFILER = {"distributed.worker.profile.enabled": False}


@dataclass(frozen=True, slots=True)
class Where:
    """Where a batch runs (see the module docstring)."""

    scheduler: str | None = None  # tcp://HOST:8786 of a running cluster
    workers: int | None = None  # local worker processes (default: the cores)

    def local_workers(self, jobs: int) -> int:
        """How many local processes for ``jobs`` jobs (0 when a scheduler is given)."""
        if self.scheduler:
            return 0
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers must be >= 1, not {self.workers}")
        return max(1, min(self.workers or os.cpu_count() or 1, jobs))


class Handle(Protocol):
    """What :meth:`Batch.submit` returns: a Dask future, or a job run here."""

    def result(self) -> Any: ...


class _Here:
    """A job run in this process when its result is first asked for."""

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self.fn, self.args = fn, args
        self.done, self.value = False, None

    def result(self) -> Any:
        if not self.done:
            args = [a.result() if isinstance(a, _Here) else a for a in self.args]
            self.value, self.done = self.fn(*args), True
            self.fn, self.args = _nothing, ()  # the inputs may be large: let them go
        return self.value


def _nothing() -> None:
    return None


class Batch:
    """A context: jobs submitted inside run on the cluster ``where`` names."""

    def __init__(self, where: Where, jobs: int) -> None:
        self.where = where
        self.processes = where.local_workers(jobs)
        self._client: Any = None
        self._cluster: Any = None

    @property
    def here(self) -> bool:
        return self.processes == 1

    def __enter__(self) -> Batch:
        if self.here:
            return self
        import dask  # noqa: PLC0415 (seconds to import)
        from distributed import Client, LocalCluster  # noqa: PLC0415

        if self.where.scheduler:
            self._client = Client(self.where.scheduler, set_as_default=False)
        else:
            # Ctrl-C is this process's: it closes the cluster, which stops the workers.
            # The workers start with SIGINT ignored (an ignored signal stays ignored
            # through fork and exec, and Python leaves it so), so a terminal's Ctrl-C,
            # sent to the whole process group, does not make each of them print its
            # own traceback.  The price: one pressed while they start is lost.
            # the workers' statistical profiler samples every thread's stack 100 times a
            # second: it made the filter's jobs 3-5 times slower (a cluster of
            # `dask worker`s wants DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False)
            with _sigint_ignored(), dask.config.set(NO_PROFILER):
                self._cluster = LocalCluster(
                    n_workers=self.processes,
                    threads_per_worker=1,  # the filter is pure Python: one job per process
                    processes=True,
                    host="127.0.0.1",  # a batch's own cluster: nothing beyond loopback
                    dashboard_address="127.0.0.1:0",  # its status page: any free port
                    silence_logs=logging.CRITICAL,  # a closing cluster logs lost heartbeats
                )
            self._client = Client(self._cluster, set_as_default=False)
        return self

    def __exit__(self, *exc: object) -> None:
        # closing a LocalCluster stops its worker processes, running jobs included, so
        # Ctrl-C stops the whole batch at once
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    def submit(self, fn: Callable[..., Any], *args: Any) -> Handle:
        if self._client is None:
            return _Here(fn, args)
        # pure=False: a long-lived cluster must not hand back an earlier batch's result
        # for a file that has changed since
        future: Handle = self._client.submit(fn, *args, pure=False)
        return future

    def completed(self, handles: Sequence[Handle]) -> Iterator[tuple[int, Any]]:
        """``(index, result)`` of each job as it finishes (here: in order).  A job's
        exception is raised here, as it was raised by the job."""
        if self._client is None:
            for index, handle in enumerate(handles):
                yield index, handle.result()
            return
        from distributed import as_completed  # noqa: PLC0415

        index_of = {id(h): i for i, h in enumerate(handles)}
        for future in as_completed(list(handles), loop=self._client.loop):
            yield index_of[id(future)], future.result()

    def in_order(
        self, handles: Sequence[Handle], progress: Progress | None = None
    ) -> Iterator[Any]:
        """The results in submission order, each as soon as all before it are in; the
        progress steps as each finishes."""
        waiting: dict[int, Any] = {}
        next_index = 0
        for index, value in self.completed(handles):
            if progress is not None:
                progress.step()
            waiting[index] = value
            while next_index in waiting:
                yield waiting.pop(next_index)
                next_index += 1


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set a handler: leave it to that thread
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class Progress:
    """A batch's progress on ``stream``: a bar on a terminal, otherwise one line a step
    (``[evaluate] ran 12/180 paper-ar 10 s drive03 (4.1 s)``), nothing when None."""

    def __init__(self, command: str, label: str, total: int, stream: TextIO | None) -> None:
        self.command, self.label, self.total, self.stream = command, label, total, stream
        self.done = 0
        self.start = time.perf_counter()
        self._bar: Any = None
        if stream is not None and stream.isatty():
            from rich.console import Console  # noqa: PLC0415
            from rich.progress import Progress as Bar  # noqa: PLC0415

            self._bar = Bar(console=Console(file=stream), transient=False)
            self._task = self._bar.add_task(f"{command} {label}", total=total)
            self._bar.start()

    def step(self, what: str = "") -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.update(self._task, advance=1)
            if self.done >= self.total:
                self.close()
        elif self.stream is not None and what:
            elapsed = time.perf_counter() - self.start
            print(
                f"[{self.command}] {self.label} {self.done}/{self.total} {what} ({elapsed:.1f} s)",
                file=self.stream,
                flush=True,
            )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- local paths and fsspec URLs --------------------------------------------------


def is_url(where: str | Path) -> bool:
    return "://" in str(where)


def _local_path(where: str | Path) -> Path | None:
    """The local path of a plain path or a ``file://`` URL; None for any other URL."""
    text = str(where)
    if not is_url(text):
        return Path(text)
    fs, path = fsspec.core.url_to_fs(text)
    if "file" in fs.protocol:  # a str or a tuple of names
        return Path(path)
    return None


def name_of(where: str | Path) -> str:
    """The file name at the end of a path or URL."""
    return str(where).rstrip("/").rsplit("/", 1)[-1]


def join(directory: str | Path, name: str) -> str:
    """``directory/name`` for a path or a URL."""
    text = str(directory)
    if is_url(text):
        return text.rstrip("/") + "/" + name
    return str(Path(text) / name)


def exists(where: str | Path) -> bool:
    """Whether a path or URL names an existing file."""
    local = _local_path(where)
    if local is not None:
        return local.is_file()
    fs, path = fsspec.core.url_to_fs(str(where))
    return bool(fs.isfile(path))


@contextlib.contextmanager
def local_input(where: str | Path) -> Iterator[Path]:
    """A local file with the contents (and the name) of ``where``: the file itself for a
    path or ``file://``, a temporary copy of any other URL."""
    local = _local_path(where)
    if local is not None:
        yield local
        return
    with tempfile.TemporaryDirectory(prefix="memsnav-input-") as tmp:
        copy = Path(tmp) / name_of(where)
        with fsspec.open(str(where), "rb") as src, open(copy, "wb") as dst:
            shutil.copyfileobj(src, dst, 1 << 20)
        yield copy


@contextlib.contextmanager
def local_output(where: str | Path) -> Iterator[Path]:
    """A local path to write ``where`` through: the path itself for a path or
    ``file://`` (the writer keeps its own safety: whole files, no writing over an
    input); for any other URL a temporary file, uploaded when the block ends well."""
    local = _local_path(where)
    if local is not None:
        yield local
        return
    with tempfile.TemporaryDirectory(prefix="memsnav-output-") as tmp:
        path = Path(tmp) / name_of(where)
        yield path
        if path.exists():
            fs, remote = fsspec.core.url_to_fs(str(where))
            fs.put(str(path), remote, recursive=path.is_dir())


def make_directory(where: str | Path) -> None:
    """``mkdir -p`` for a path or URL (object stores have no directories to make)."""
    local = _local_path(where)
    if local is not None:
        local.mkdir(parents=True, exist_ok=True)
    else:
        fs, path = fsspec.core.url_to_fs(str(where))
        fs.makedirs(path, exist_ok=True)


def missing(paths: Iterable[str | Path], config: Path | None = None) -> list[str]:
    """The paths and URLs (and the --config file) that name no existing file, for a
    one-line error."""
    return [str(p) for p in [*paths, *([config] if config else [])] if not exists(p)]
