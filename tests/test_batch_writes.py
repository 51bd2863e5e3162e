"""A launch's batches written in worker processes: the same bytes as on threads, the
fallback to threads when a worker fails, and the choice of the workers."""

from __future__ import annotations

from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pytest
from test_montecarlo_run import SEQ_TINY, _same_store, run

from warp_scsg.montecarlo import batch_writes, runner
from warp_scsg.montecarlo.batch_writes import (
    BatchPayload,
    WriteProcesses,
    write_batches,
    write_processes_for,
)
from warp_scsg.montecarlo.store import StudyStore, history_dataset
from warp_scsg.montecarlo.study import StudyError


def _payloads(n_batches: int = 3, size: int = 5) -> list[BatchPayload]:
    rng = np.random.default_rng(11)
    out = []
    for k in range(n_batches):
        a, b = k * size, (k + 1) * size
        inst = np.arange(a, b, dtype=np.int64)
        hist = None
        if k == 1:
            hist = history_dataset(
                inst[:1], np.linspace(0.0, 0.01, 4), {"omega_motor": rng.normal(size=(1, 4))}
            )
        out.append(
            BatchPayload(
                a,
                b,
                inst,
                {"lsc_max": rng.normal(size=(size, 2, 4)), "status": np.zeros(size, np.int32)},
                {
                    "traction_speed": np.full(size, 3.0),
                    "coal_hardness": np.full(1, 2.5),
                    "pin_error_tangential": rng.normal(0.0, 1e-5, (size, 2, 4)),
                },
                inst // 10,
                inst % 10,
                {"device": "cpu", "precision": "fp32", "wall_seconds": 0.5},
                {},
                hist,
            )
        )
    return out


def _store(path) -> StudyStore:
    (path / "batches").mkdir(parents=True)
    (path / "tmp").mkdir()
    return StudyStore(path, {})


def _files(root) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted((root / "batches").rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def workers():
    """One worker process for the module (each spawn imports the writer's packages)."""
    procs = WriteProcesses(1)
    yield procs
    procs.close()


class _Shared:
    """``workers`` lent to a run: its batches counted, the workers kept at its end."""

    def __init__(self, procs: WriteProcesses, used: list[int]):
        self.procs, self.used = procs, used

    usable = property(lambda self: self.procs.usable)
    failed = property(lambda self: self.procs.failed)

    def submit(self, root, p):
        self.used.append(p.start)
        return self.procs.submit(root, p)

    def fail(self, exc: BaseException) -> None:
        self.procs.fail(exc)

    def close(self) -> None:
        pass


def test_workers_write_the_bytes_threads_write(workers, tmp_path):
    payloads = _payloads()
    on_threads = write_batches(_store(tmp_path / "threads"), payloads)
    log: list[str] = []
    in_workers = write_batches(_store(tmp_path / "procs"), payloads, procs=workers, log=log)
    assert workers.failed is None and not log  # every batch was written by the worker
    assert in_workers == on_threads  # names, digests, failed counts
    a, b = _files(tmp_path / "threads"), _files(tmp_path / "procs")
    assert len(a) == 3 * 2 + 1 + 0  # data + SHA256SUMS a batch, one history
    assert a == b


class _Broken(WriteProcesses):
    """Workers that fail every batch: their futures raise, or (``at_submit``) the pool
    refuses the batch."""

    def __init__(self, at_submit: bool = False) -> None:  # no processes
        self.n, self.failed, self._closed, self.submitted = 1, None, False, 0
        self.at_submit = at_submit

    def submit(self, root, p):
        self.submitted += 1
        if self.at_submit:
            raise BrokenProcessPool("the pool broke")
        fut: Future = Future()
        fut.set_exception(BrokenProcessPool("a worker died"))
        return fut

    def close(self) -> None:
        self._closed = True


@pytest.mark.parametrize("at_submit", [False, True])
def test_a_failed_worker_write_is_written_here_and_the_workers_given_up(tmp_path, at_submit):
    payloads = _payloads()
    procs, log = _Broken(at_submit), []
    got = write_batches(_store(tmp_path / "s"), payloads, procs=procs, log=log)
    assert [i.name for i in got] == [f"b{p.start:09d}-{p.stop:09d}" for p in payloads]
    assert procs.failed is not None and ("broke" if at_submit else "died") in procs.failed
    assert len(log) == 1 and "given up" in log[0]
    assert not procs.usable
    assert procs.submitted == (1 if at_submit else 3)
    # the next launch goes to threads without asking the workers
    write_batches(_store(tmp_path / "t"), payloads, procs=procs, log=log)
    assert procs.submitted == (1 if at_submit else 3) and len(log) == 1
    assert _files(tmp_path / "s") == _files(tmp_path / "t")


def test_the_worker_count_from_the_environment_and_the_host(monkeypatch):
    import importlib

    devices = importlib.import_module("warp_scsg.devices")
    monkeypatch.delenv(batch_writes.WRITE_PROCESSES_ENV, raising=False)
    monkeypatch.setattr(devices, "usable_cores", lambda: 16)
    made = []
    monkeypatch.setattr(batch_writes, "WriteProcesses", lambda n: made.append(n) or n)
    assert write_processes_for("cpu") is None  # the CPU kernel keeps the cores
    assert write_processes_for("cuda:0,1") is None  # each device's worker writes
    assert write_processes_for("cuda:0") == 8
    monkeypatch.setattr(devices, "usable_cores", lambda: 6)
    assert write_processes_for("cuda:0") is None  # no cores to spare
    monkeypatch.setenv(batch_writes.WRITE_PROCESSES_ENV, "3")
    assert write_processes_for("cpu") == 3
    monkeypatch.setenv(batch_writes.WRITE_PROCESSES_ENV, "0")
    assert write_processes_for("cuda:0") is None
    for bad in ("two", "-1", "1.5"):
        monkeypatch.setenv(batch_writes.WRITE_PROCESSES_ENV, bad)
        with pytest.raises(StudyError, match=f"WARP_SCSG_WRITE_PROCESSES: .*got '{bad}'"):
            write_processes_for("cuda:0")
    assert made == [8, 3]


def test_a_study_written_by_workers_is_the_study_written_on_threads(workers, monkeypatch, tmp_path):
    used: list[int] = []
    monkeypatch.setattr(runner, "write_processes_for", lambda device: _Shared(workers, used))
    procs = run(SEQ_TINY, tmp_path / "procs")
    assert procs.finished and procs.n_done == 8
    # the two looks' launches, two batches (cells) each, every one written by a worker
    assert sorted(used) == [0, 2, 4, 6] and procs.batches_computed == 4
    assert workers.failed is None and not any("given up" in line for line in procs.log)
    monkeypatch.setattr(runner, "write_processes_for", lambda device: None)
    threads = run(SEQ_TINY, tmp_path / "threads")
    _same_store(tmp_path / "procs", tmp_path / "threads")
    assert threads.n_done == 8


SCRIPT = """
import os, sys
from warp_scsg.montecarlo.batch_writes import WriteProcesses
procs = WriteProcesses(1)  # no main guard: a worker that imported this would run it again
print("started", flush=True)
procs._thread.join()
print("worker", procs._ex.submit(os.getpid).result() != os.getpid(), procs.failed, flush=True)
procs.close()
"""


@pytest.mark.slow
def test_workers_do_not_run_a_script_without_a_main_guard(tmp_path):
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text(SCRIPT)
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300
    ).stdout
    assert out.splitlines() == ["started", "worker True None"]
