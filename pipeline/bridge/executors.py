"""Where the per-recording work runs: this process, local processes, or Dask.

An executor maps a picklable module-level function over a list of items and
yields ``(index, Outcome)`` as the items finish, in any order.  A failure of
one item (an exception in the function, a worker that died) becomes that
item's outcome; the others go on.
"""

from __future__ import annotations

import os
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Protocol, Sequence

from pipeline.errors import ParameterError, PipelineError


@dataclass(frozen=True)
class Outcome:
    """Result of one item: ``value`` when ``ok``, else ``error`` (one line)."""

    ok: bool
    value: Any = None
    error: str = ""


def describe_error(exc: BaseException) -> str:
    """One line for a row's status: a PipelineError's message, or the type and message of a bug."""
    if isinstance(exc, PipelineError):
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    msg = str(exc).splitlines()[0] if str(exc) else ""
    return f"internal error: {type(exc).__name__}: {msg}".rstrip(": ")


def call_safely(fn: Callable[[Any], Any], item: Any) -> Outcome:
    """Run ``fn(item)`` and turn any exception into a failed Outcome."""
    try:
        return Outcome(True, fn(item))
    except Exception as exc:  # one item's failure must not stop the batch
        if os.environ.get("PIPELINE_DEBUG"):
            traceback.print_exc()
        return Outcome(False, error=describe_error(exc))


class Executor(Protocol):
    """Maps a function over items, yielding results as they complete."""

    def map_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Outcome]]:
        ...

    def close(self) -> None:
        ...


class SerialExecutor:
    """Everything in this process, in order (debugging, tests, one worker)."""

    name = "serial"

    def map_unordered(self, fn, items):
        for i, item in enumerate(items):
            yield i, call_safely(fn, item)

    def close(self) -> None:
        pass


class LocalExecutor:
    """A pool of local processes (concurrent.futures.ProcessPoolExecutor).

    Parameters
    ----------
    workers : int, optional
        Number of processes; default: the CPU count (at most the number of items).
    """

    name = "local"

    def __init__(self, workers: int | None = None):
        if workers is not None and workers < 1:
            raise ParameterError(f"--workers must be >= 1, got {workers}")
        self.workers = workers or os.cpu_count() or 1

    def map_unordered(self, fn, items):
        if not items:
            return
        n = min(self.workers, len(items))
        if n == 1:
            yield from SerialExecutor().map_unordered(fn, items)
            return
        with ProcessPoolExecutor(max_workers=n) as pool:
            futures = {pool.submit(call_safely, fn, item): i for i, item in enumerate(items)}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        out = fut.result()
                    except Exception as exc:  # the worker process died
                        out = Outcome(False, error=f"worker failed: {describe_error(exc)}")
                    yield futures[fut], out

    def close(self) -> None:
        pass


class DaskExecutor:
    """Tasks on a running Dask distributed cluster (``--scheduler ADDRESS``).

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``tcp://10.0.0.5:8786``.
    timeout : float
        Seconds to wait for the connection.
    """

    name = "dask"

    def __init__(self, address: str, timeout: float = 20.0):
        try:
            from dask.distributed import Client
        except ImportError as exc:  # pragma: no cover - dask[distributed] is a dependency
            raise ParameterError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from exc
        self.address = address
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ParameterError(f"cannot reach the Dask scheduler at {address}: {exc}") from None

    def map_unordered(self, fn, items):
        if not items:
            return
        from dask.distributed import as_completed
        futures = [self.client.submit(call_safely, fn, item, pure=False, key=f"pipeline-{i}-{os.urandom(4).hex()}")
                   for i, item in enumerate(items)]
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures, loop=self.client.loop):
            try:
                out = fut.result()
            except Exception as exc:  # the worker was lost
                out = Outcome(False, error=f"worker failed: {describe_error(exc)}")
            yield index[fut.key], out
            fut.release()

    def close(self) -> None:
        self.client.close()


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor for ``--workers`` / ``--scheduler`` (Dask when an address is given)."""
    if scheduler:
        return DaskExecutor(scheduler)
    if workers == 1:
        return SerialExecutor()
    return LocalExecutor(workers)
