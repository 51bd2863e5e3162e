"""Writing a launch's batches into the store: side by side on host threads, or, on a
host with cores to spare beside one CUDA device, in worker processes.

A batch write is its Dataset (xarray), its Zarr files (encoding, Blosc, the zip) and
their hashes and syncs. The compression, hashing and syncing release the GIL, the rest
is Python; on threads the Python parts of a launch's batches run one at a time, which
after the last launch of a study is time the device is idle. Worker processes run them
side by side. Both paths write through :func:`put_payload`, so a batch's bytes do not
depend on where it was written.

:class:`WriteProcesses` are started when the run knows its device
(:func:`write_processes_for`), so that their imports run while the first launch
computes. A worker ignores Ctrl-C: the run's writer finishes what was computed, as on
threads. A write that fails in a worker (a process that died, say) is written again on
the caller's thread, where a real failure (a full disk) raises as it would have there,
and the later launches are written on threads.
"""

from __future__ import annotations

import os
import sys
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .store import BatchInfo, StudyStore, batch_dataset
from .study import StudyError

__all__ = [
    "WRITE_PROCESSES_ENV",
    "WRITE_THREADS",
    "BatchPayload",
    "WriteProcesses",
    "put_payload",
    "write_batches",
    "write_processes_for",
]

#: threads that write the batches of one launch side by side, at most (and no more than
#: the usable cores, or two): a batch's compression, hashing and syncing release the GIL
WRITE_THREADS = 8
#: worker processes at most, where :func:`write_processes_for` starts them
WRITE_PROCESSES = 8
#: usable cores from which a run on one CUDA device writes in worker processes (the
#: Warp CPU path keeps every core for its kernel and writes on threads)
PROCESS_CORES = 8
#: the environment variable that sets the worker processes: 0 for none (threads), N for
#: N on any device; unset, :func:`write_processes_for` decides
WRITE_PROCESSES_ENV = "WARP_SCSG_WRITE_PROCESSES"


@dataclass
class BatchPayload:
    """What one batch's write needs, as plain arrays (picklable): instances
    [start, stop), their statistics and inputs (name -> array, leading axis the
    instances, or 1 for an input shared by all), sweep points and samples (n,), the
    batch attributes, the design axes' values (axis -> (n,)) and the kept histories
    (an xarray Dataset, or None)."""

    start: int
    stop: int
    instances: np.ndarray
    stats: dict[str, np.ndarray]
    inputs: dict[str, np.ndarray]
    sweep_point: np.ndarray
    sample: np.ndarray
    attrs: dict[str, Any]
    design: dict[str, np.ndarray] = field(default_factory=dict)
    history: Any | None = None


def put_payload(store: StudyStore | str | Path, p: BatchPayload, commit: bool = False) -> BatchInfo:
    """Write batch ``p`` into ``store`` (a store, or its folder): atomically, the
    manifest left to the caller (:meth:`StudyStore.put_batch`; with ``commit``, a
    distributed worker's :meth:`StudyStore.commit_batch`)."""
    st = store if isinstance(store, StudyStore) else StudyStore(store, {})
    ds = batch_dataset(
        p.instances, p.stats, p.inputs, p.sweep_point, p.sample, attrs=p.attrs, design=p.design
    )
    if commit:
        return st.commit_batch(p.start, p.stop, ds, p.history)
    return st.put_batch(p.start, p.stop, ds, p.history)


def _worker_start() -> None:
    """A worker's start: Ctrl-C left to the run (which waits for the writes in flight),
    and the writer's packages imported before the first batch arrives."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import numcodecs  # noqa: F401
    import xarray  # noqa: F401
    from xarray import conventions  # noqa: F401
    from xarray.backends import zarr  # noqa: F401


def _ready() -> int:
    return os.getpid()


def _write_in_worker(root: str, p: BatchPayload) -> BatchInfo:
    return put_payload(root, p)


class WriteProcesses:
    """``n`` worker processes (spawned, so that a process holding a CUDA context forks
    nothing) that write batches with :func:`put_payload`. They are started on a helper
    thread (spawning takes the caller some 10 ms a worker), which the first
    :meth:`submit` waits for."""

    def __init__(self, n: int):
        import threading

        if n < 1:
            raise ValueError(f"n: must be >= 1, got {n}")
        self.n = n
        #: why the workers stopped being used (None while they are)
        self.failed: str | None = None
        self._ex: Any = None
        self._closed = False
        self._thread = threading.Thread(target=self._start, name="scsg-writers", daemon=True)
        self._thread.start()

    def _start(self) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # A spawned child imports the parent's __main__ (so that functions defined there
        # unpickle). The workers run this module's functions only, and a caller's script
        # without a main guard would run again in each, so they are shown none while
        # they start; the pool spawns a worker a task while none is idle, so n tasks
        # start all n now.
        main = sys.modules.get("__main__")
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            ex = ProcessPoolExecutor(
                self.n, mp_context=mp.get_context("spawn"), initializer=_worker_start
            )
            for _ in range(self.n):
                ex.submit(_ready)
        except Exception as exc:  # noqa: BLE001 - no workers: the batches go to threads
            self.fail(exc)
            return
        finally:
            if main is not None:
                sys.modules["__main__"] = main
        self._ex = ex

    @property
    def usable(self) -> bool:
        """Whether batches go to the workers (False once given up or closed)."""
        return self.failed is None and not self._closed

    def submit(self, root: Path, p: BatchPayload) -> Any:
        """The future of batch ``p``'s write into the store at ``root`` (raises where
        the workers did not start)."""
        self._thread.join()
        if self._ex is None:
            raise RuntimeError(f"the batch writer processes did not start ({self.failed})")
        return self._ex.submit(_write_in_worker, str(root), p)

    def fail(self, exc: BaseException) -> None:
        """Stop using the workers after ``exc`` (the later batches go to threads)."""
        if self.failed is None:
            self.failed = f"{exc.__class__.__name__}: {exc}"

    def close(self) -> None:
        """Wait for the writes in flight and end the workers."""
        self._closed = True
        self._thread.join()
        if self._ex is not None:
            ex, self._ex = self._ex, None
            ex.shutdown(wait=True, cancel_futures=False)


def write_processes_for(device: str) -> WriteProcesses | None:
    """The worker processes a run on ``device`` writes its batches with, or None for
    threads: ``WARP_SCSG_WRITE_PROCESSES`` where it is set (0: none), else
    min(8, cores / 2) on one CUDA device of a host with at least 8 usable cores."""
    from warp_scsg.devices import usable_cores

    raw = os.environ.get(WRITE_PROCESSES_ENV, "").strip()
    if raw:
        try:
            n = int(raw)
        except ValueError:
            n = -1
        if n < 0:
            raise StudyError(
                f"{WRITE_PROCESSES_ENV}: must be a whole number >= 0 (0: write on threads), "
                f"got {raw!r}"
            )
    else:
        cores = usable_cores()
        one_cuda = device.startswith("cuda") and "," not in device
        n = min(WRITE_PROCESSES, cores // 2) if one_cuda and cores >= PROCESS_CORES else 0
    return WriteProcesses(n) if n > 0 else None


def write_batches(
    store: StudyStore,
    payloads: list[BatchPayload],
    commit: bool = False,
    procs: WriteProcesses | None = None,
    log: list[str] | None = None,
) -> list[BatchInfo]:
    """Write ``payloads`` into ``store``, in order: in the worker processes ``procs``
    where they are usable (not for ``commit``, a distributed worker's write), else on
    up to :data:`WRITE_THREADS` host threads. A batch whose worker write fails is
    written again here (``log`` told once that the workers are given up)."""
    from warp_scsg.devices import host_map, host_threads

    if procs is None or not procs.usable or commit or len(payloads) < 2:
        threads = host_threads(len(payloads), WRITE_THREADS, at_least=2)
        return host_map(lambda p: put_payload(store, p, commit), payloads, threads, "scsg-write")

    def give_up(exc: BaseException) -> None:
        if procs.failed is None and log is not None:
            log.append(
                f"batch writer processes given up ({exc.__class__.__name__}: {exc}); "
                "the batches are written in this process"
            )
        procs.fail(exc)

    futs: list[Any] = []
    for p in payloads:
        try:
            futs.append(procs.submit(store.path, p) if procs.usable else None)
        except Exception as exc:  # noqa: BLE001 - a pool that broke: threads take over
            give_up(exc)
            futs.append(None)
    out: list[BatchInfo | None] = []
    for fut in futs:
        try:
            out.append(fut.result() if fut is not None else None)
        except Exception as exc:  # noqa: BLE001 - written again here, which raises what is real
            give_up(exc)
            out.append(None)
    redo = [k for k, info in enumerate(out) if info is None]
    if redo:
        threads = host_threads(len(redo), WRITE_THREADS, at_least=2)
        again = host_map(lambda k: put_payload(store, payloads[k]), redo, threads, "scsg-write")
        for k, info in zip(redo, again, strict=True):
            out[k] = info
    return [info for info in out if info is not None]
