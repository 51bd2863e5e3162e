"""Batches of a study: computed in one launch of ``warp_scsg.simulate``, written as
batches of the store, retried once as two halves.

The machinery the local runner (:mod:`.runner`), a sequential study's looks
(:mod:`.looks`) and the Dask workers (:mod:`.distributed`) share: the keyword arguments
of ``simulate`` for a study (:func:`simulate_kwargs`), computing instance ranges with
their histories and the reference runs in the same launch, drawing the next launch's
inputs ahead, and recovering a failed launch (:class:`Batches`), the reference runs
(:class:`Reference`), the progress bar (:class:`Progress`), the writer thread
(:class:`Writer`) and the failure of a study (:class:`StudyFailed`).

A run overlaps three things: while the device runs launch k, a helper thread draws the
inputs of launch k + 1 (:meth:`Batches.prefetch`) and the writer thread writes the
batches of launch k - 1 (:class:`Writer`, one write in flight, in launch order).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .mapping import INPUT_FIELDS
from .preparation import Prepared, model_fingerprint
from .profile import StudyProfile
from .store import BatchInfo, StoreError, StudyStore, batch_dataset, history_dataset
from .study import StudyError, one_line

if TYPE_CHECKING:
    from warp_scsg.simulate import PreparedStart

__all__ = [
    "MAX_GPU_BATCH",
    "auto_batch_size",
    "StudyFailed",
    "Progress",
    "Reference",
    "Writer",
    "Batches",
    "Computed",
    "simulate_kwargs",
    "is_config_error",
    "split_ranges",
]


#: Instances per launch at most on a CUDA device.
MAX_GPU_BATCH = 65_536
#: Rough device memory per instance of the fp32 kernel [bytes] (states, inputs,
#: accumulators, with margin); used to size GPU batches.
BYTES_PER_INSTANCE = 16_384
#: threads that write the batches of one launch side by side, at most (and no more than
#: the usable cores, or two): a batch's compression, hashing and syncing release the GIL
WRITE_THREADS = 8


class StudyFailed(RuntimeError):
    """A study stopped: a batch failed twice. Finished batches are kept."""


def simulate_kwargs(
    sim: Any, device: str, precision: str, cpu_workers: int | None
) -> dict[str, Any]:
    """Keyword arguments of ``warp_scsg.simulate`` for a study's simulation section."""
    kw: dict[str, Any] = dict(
        duration=sim.duration,
        dt=sim.dt,
        window_start=sim.window_start,
        device=device,
        precision=precision,
        layout=sim.layout,
    )
    if device == "cpu":
        kw["cpu_workers"] = cpu_workers  # None: every core
    return kw


def split_ranges(ranges: list[tuple[int, int]], size: int) -> list[tuple[int, int]]:
    out = []
    for a, b in ranges:
        for s in range(a, b, size):
            out.append((s, min(b, s + size)))
    return out


def auto_batch_size(device: str, n_remaining: int, n_workers: int) -> int:
    """First batch size for a device when the study leaves it to the runner."""
    if device.startswith("cuda"):
        free = None
        try:
            from warp_scsg.devices import device_free_bytes

            free = device_free_bytes(device)
        except Exception:  # noqa: BLE001 - best effort; fall back to the cap
            free = None
        # several devices of one host (cuda:I,J,...) take a share of each batch
        k = device.count(",") + 1
        cap = MAX_GPU_BATCH * k
        if free:
            cap = max(1024 * k, min(cap, int(0.5 * free / BYTES_PER_INSTANCE)))
        return max(1, min(n_remaining, cap))
    if device == "numpy":
        return max(1, min(n_remaining, 64))
    return max(1, min(n_remaining, 4 * n_workers))


class Progress:
    """tqdm bar over instances; fractional updates from simulate's progress callback."""

    def __init__(self, total: int, initial: int, enabled: bool, desc: str):
        self.bar = None
        self.pos = float(initial)
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=total,
                initial=initial,
                desc=desc,
                unit="inst",
                file=sys.stderr,
                dynamic_ncols=True,
                smoothing=0.05,
                bar_format="{l_bar}{bar}| {n:.0f}/{total} inst "
                "[{elapsed}<{remaining}, {rate_fmt}{postfix}]",
            )

    def to(self, position: float) -> None:
        if self.bar is not None and position > self.pos:
            self.bar.update(position - self.pos)
        self.pos = max(self.pos, position)

    def postfix(self, **kw: Any) -> None:
        if self.bar is not None:
            self.bar.set_postfix(kw, refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def simulate_batch(
    prep: Prepared,
    instances: np.ndarray,
    arrays: dict[str, np.ndarray],
    device: str,
    precision: str,
    cpu_workers: int | None,
    history_local: list[int],
    progress: Callable[[int, int], None] | None,
    profile: StudyProfile,
    extra: dict[str, np.ndarray] | None = None,
    prepared: PreparedStart | None = None,
) -> tuple[dict[str, np.ndarray], Any, dict[str, np.ndarray] | None, dict[str, Any]]:
    """Run ``instances`` (their input ``arrays``), the histories of ``history_local``
    (positions in ``instances``) recorded in the same launch, and the instances of
    ``extra`` (input arrays of reference runs) appended to it. Returns (stats, the
    histories as the arguments of ``history_dataset`` or None, stats of ``extra`` or
    None, the run's meta). ``prepared``: ``warp_scsg.simulate.prepare_start`` of
    :func:`launch_inputs` of these ``arrays`` and ``extra``, made beforehand."""
    import warp_scsg

    n = len(instances)
    inputs = prepared.inputs if prepared is not None else launch_inputs(arrays, extra)
    sim = prep.study.simulation
    kw = simulate_kwargs(sim, device, precision, cpu_workers)
    req = None
    if history_local:
        req = warp_scsg.HistoryRequest(instances=tuple(history_local), every=sim.history.every)
    t0 = time.perf_counter()
    res = warp_scsg.simulate(
        prep.params, inputs, history=req, progress=progress, prepared=prepared, **kw
    )
    wall = time.perf_counter() - t0
    meta = res.meta
    compile_s = float(meta.get("compile_seconds", 0.0))
    kernel_s = float(meta.get("run_seconds", 0.0))
    profile.add("compile", compile_s)
    profile.add_kernel(kernel_s, n, inputs.n)
    profile.add("simulate_other", max(wall - compile_s - kernel_s, 0.0))
    profile.instance_steps += n * int(meta.get("n_steps", 0))
    stats = {k: np.asarray(v)[:n] for k, v in res.stats.items()}
    extra_stats = None
    if extra is not None:
        extra_stats = {k: np.asarray(v)[n:] for k, v in res.stats.items()}
    hist = None
    if history_local and res.histories:
        # packed into a Dataset by the write, on the writer's thread
        hist = (np.asarray(instances)[history_local], res.history_time, res.histories)
    return stats, hist, extra_stats, meta


def launch_inputs(arrays: dict[str, np.ndarray], extra: dict[str, np.ndarray] | None) -> Any:
    """The ``warp_scsg.InstanceInputs`` of a launch: the instances' ``arrays``, with the
    reference runs' ``extra`` appended."""
    import warp_scsg

    if extra is not None:
        arrays = {k: _stack(arrays[k], extra[k]) for k in INPUT_FIELDS}
    return warp_scsg.InstanceInputs.from_dict(arrays)


def batch_attrs(device: str, precision: str, wall: float) -> dict[str, Any]:
    return {
        "device": device,
        "precision": precision,
        "wall_seconds": round(wall, 3),
        "model_fingerprint": model_fingerprint(),
    }


def _stack(a: Any, b: Any) -> np.ndarray:
    """Two input arrays one after the other along the instance axis; a trailing axis of
    length 1 in one (the tooth axis of ``pitch_deviation`` of a gearbox without pitch
    content, say) is broadcast to the other's."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape[1:] != b.shape[1:]:
        tail = np.broadcast_shapes(a.shape[1:], b.shape[1:])
        a = np.broadcast_to(a, a.shape[:1] + tail)
        b = np.broadcast_to(b, b.shape[:1] + tail)
    return np.concatenate([a, b])


def rows_of(a: Any, sl: slice, n: int) -> np.ndarray:
    """Rows ``sl`` of an input array of leading axis n (or 1: shared, kept as is)."""
    a = np.asarray(a)
    return a[sl] if a.shape[0] == n else a


@dataclass
class Batches:
    """How one run computes and writes its batches: the prepared study, the store, the
    device, precision and CPU processes, the progress bar, the profile and the run's log.

    The local runner (:mod:`.runner`), a sequential study's looks (:mod:`.looks`) and the
    Dask workers (:mod:`.distributed`) compute through it: :meth:`compute` runs instance
    ranges in one launch and returns their write, :meth:`launch` hands that write to the
    store's :class:`Writer` and recovers a failed launch (:meth:`recover`: the reference
    runs alone, the ranges again as two halves). :meth:`prefetch` draws the host inputs
    of the next launch on a helper thread while the current one runs; an instance's
    inputs are a deterministic function of its index, so a prefetched launch computes
    and writes the same bytes as one drawn in place."""

    prep: Prepared
    store: StudyStore
    device: str
    precision: str
    cpu_workers: int | None
    bar: Progress
    profile: StudyProfile
    log: list[str] = field(default_factory=list)
    #: global indices of the instances whose histories are kept (None: the study's)
    history: tuple[int, ...] | None = None
    #: called with the statistics of every launch computed here (:class:`Computed`)
    on_computed: Callable[[Computed], None] | None = None
    _ahead: Any = field(default=None, init=False, repr=False)
    _pool: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.history is None:
            self.history = self.prep.history_instances

    # ------------------------------------------------------------ inputs
    def prefetch(self, ranges: list[tuple[int, int]]) -> None:
        """Start drawing the host inputs of ``ranges`` on the helper thread (the next
        :meth:`compute` of the same ranges takes them; any other discards them)."""
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="scsg-inputs")
        inst = _instances(ranges)
        fut = self._pool.submit(self._draw_ahead, inst)
        self._ahead = (tuple(ranges), fut)

    def _draw_ahead(self, inst: np.ndarray) -> tuple[dict[str, np.ndarray], Any]:
        """The host inputs of ``inst`` and, where the launch runs in this process (one
        CUDA device, or one CPU process), their start as ``simulate`` would prepare it."""
        t0 = time.perf_counter()
        try:
            arrays = self.prep.inputs_for(inst)
            return arrays, self._start(arrays, None)
        finally:
            self.profile.add("inputs_ahead", time.perf_counter() - t0)

    def _start(self, arrays: dict[str, np.ndarray], extra: dict[str, np.ndarray] | None) -> Any:
        """``warp_scsg.simulate.prepare_start`` of a launch's inputs where the launch runs
        in this process (one CUDA device, or one CPU process), else None (the workers of
        several devices or CPU processes prepare their own shares)."""
        here = self.device.startswith("cuda") and "," not in self.device
        if not (here or (self.device == "cpu" and self.cpu_workers == 1)):
            return None
        from warp_scsg.simulate import prepare_start

        return prepare_start(self.prep.params, launch_inputs(arrays, extra))

    def _inputs(
        self, ranges: list[tuple[int, int]], inst: np.ndarray
    ) -> tuple[dict[str, np.ndarray], Any]:
        """The host inputs of ``ranges`` and their prepared start (or None): the
        prefetched ones when they are these ranges' (the wait for them counts as
        ``inputs``), else the inputs drawn now."""
        ahead, self._ahead = self._ahead, None
        with self.profile.phase("inputs"):
            if ahead is not None:
                key, fut = ahead
                if key == tuple(ranges):
                    return fut.result()
                fut.cancel()
            return self.prep.inputs_for(inst), None

    def close(self, writer: Writer | None = None) -> None:
        """End the run: the last write of ``writer`` waited for (its error raised here),
        the helper thread ended (a prefetch nobody took is dropped), the bar closed."""
        try:
            if writer is not None:
                writer.close()
        finally:
            if self._pool is not None:
                self._ahead = None
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None
            self.bar.close()

    # ----------------------------------------------------------- compute
    def compute(
        self,
        ranges: list[tuple[int, int]],
        reference: Reference | None = None,
        commit: bool = False,
        ahead: list[tuple[int, int]] | None = None,
    ) -> Callable[[], list[BatchInfo]]:
        """Compute the instances of ``ranges`` (disjoint [start, stop) pairs) in one
        launch, with the reference runs when ``reference`` is given; ``ahead``, the next
        launch's ranges, has its inputs drawn (:meth:`prefetch`) from the moment this
        launch's own are ready, so that the two do not share the host; returns the function
        that writes each range as its own batch (with ``commit``, a distributed worker's
        write: the batches only, the manifest left to the client,
        :meth:`StudyStore.commit_batch`). A sequential study's look runs the undecided
        cells' ranges, which are not contiguous, together."""
        prep, store, bar = self.prep, self.store, self.bar
        device, precision = self.device, self.precision
        inst = _instances(ranges)
        wanted = set(self.history or ())
        hist_local = [k for k, i in enumerate(inst.tolist()) if i in wanted]
        base = bar.pos
        n = int(inst.size)
        n_all = n + (reference.n if reference is not None else 0)

        def cb(done: int, total: int) -> None:
            if total > 0:
                bar.to(base + n * min(done, total) / total)

        t0 = time.perf_counter()
        arrays, started = self._inputs(ranges, inst)
        extra = reference.arrays if reference is not None else None
        if extra is not None:
            started = None  # a prefetched start is of the instances alone
        if started is None and ahead:
            with self.profile.phase("inputs"):
                started = self._start(arrays, extra)
        if ahead:
            self.prefetch(ahead)
        stats, kept, ref_stats, meta = simulate_batch(
            prep,
            inst,
            arrays,
            device,
            precision,
            self.cpu_workers,
            hist_local,
            cb,
            self.profile,
            extra=extra,
            prepared=started,
        )
        wall = time.perf_counter() - t0
        bar.to(base + n)
        if self.on_computed is not None:
            self.on_computed(Computed(list(ranges), inst, stats, arrays))

        def write() -> list[BatchInfo]:
            hist = history_dataset(*kept) if kept is not None else None
            if reference is not None and ref_stats is not None:
                run_s = float(meta.get("run_seconds", 0.0)) * reference.n / n_all
                store.write_reference(reference.dataset(ref_stats, device, precision, run_s))
            starts = np.cumsum([0] + [b - a for a, b in ranges])

            def one(k: int) -> BatchInfo:
                a, b = ranges[k]
                sl = slice(int(starts[k]), int(starts[k + 1]))
                part = inst[sl]
                h = None
                if hist is not None:
                    hi = np.asarray(hist["hist_instance"].values)
                    keep = np.flatnonzero((hi >= a) & (hi < b))
                    h = hist.isel(hist_instance=keep) if keep.size else None
                ds = batch_dataset(
                    part,
                    {k: v[sl] for k, v in stats.items()},
                    {k: rows_of(arrays[k], sl, n) for k in INPUT_FIELDS},
                    prep.design.point_of(part),
                    prep.design.sample_of(part),
                    attrs=batch_attrs(device, precision, wall * (b - a) / n),
                    design=prep.design_coords(part),
                )
                return store.commit_batch(a, b, ds, h) if commit else store.put_batch(a, b, ds, h)

            # a launch's batches are written side by side (compression, hashing and
            # syncing release the GIL), then recorded in one manifest write; a crash
            # between the two leaves complete batches that the next scan adopts
            from warp_scsg.devices import host_map, host_threads

            threads = host_threads(len(ranges), WRITE_THREADS, at_least=2)
            out = host_map(one, range(len(ranges)), threads, "scsg-write")
            if not commit:
                store.record(out)
            return out

        return write

    def run_now(self, start: int, stop: int) -> BatchInfo:
        """Compute and write instances [start, stop) now (no overlap)."""
        write = self.compute([(start, stop)])
        t0 = time.perf_counter()
        info = write()[0]
        self.profile.add("write", time.perf_counter() - t0)
        return info

    def launch(
        self,
        ranges: list[tuple[int, int]],
        writer: Writer,
        on_batch: Callable[[BatchInfo], None],
        reference: Reference | None = None,
        ahead: list[tuple[int, int]] | None = None,
    ) -> None:
        """Compute ``ranges`` in one launch (with the reference runs when ``reference``
        is given) and hand their write to ``writer``; ``ahead``, the next launch's ranges,
        has its inputs drawn meanwhile (:meth:`prefetch`). A failed launch is recovered
        (:meth:`recover`), its batches passed to ``on_batch``; a configuration error, a
        store error and Ctrl-C end the run."""
        try:
            write = self.compute(ranges, reference=reference, ahead=ahead)
        except (KeyboardInterrupt, StudyError, StoreError):
            raise
        except Exception as exc:  # noqa: BLE001 - any device or run failure
            self.recover(ranges, exc, reference is not None, writer, on_batch)
            return
        writer.submit(write)  # the previous write's error, if any, ends the run here

    # ---------------------------------------------------------- failures
    def recover(
        self,
        ranges: list[tuple[int, int]],
        exc: Exception,
        reference_pending: bool,
        writer: Writer,
        on_batch: Callable[[BatchInfo], None],
    ) -> None:
        """After a launch of ``ranges`` failed with ``exc``: a configuration error is the
        study's (one line); else the writes already submitted are waited for, the
        reference runs the launch carried (``reference_pending``) run alone, and every
        range of the launch again as two halves (:meth:`retry_halves`), each batch passed
        to ``on_batch``."""
        if is_config_error(exc):
            raise StudyError(one_line(f"simulation: {exc}")) from None
        writer.wait()
        if reference_pending:
            self.reference_with_retry()
        for a, b in ranges:
            for info in self.retry_halves(a, b, exc):
                on_batch(info)

    def retry_halves(self, a: int, b: int, first: BaseException) -> list[BatchInfo]:
        """Instances [a, b), whose launch failed with ``first``, as two halves computed
        and written now; a half that fails again stops the study (:class:`StudyFailed`)."""
        store = self.store
        msg = one_line(f"{first.__class__.__name__}: {first}")
        self.log.append(f"batch [{a}, {b}) failed ({msg}); retrying as two halves")
        self.bar.to(self.bar.pos)  # keep position
        mid = a + max(1, (b - a) // 2)
        halves = [(a, mid), (mid, b)] if mid < b else [(a, b)]
        out = []
        for lo, hi in halves:
            try:
                out.append(self.run_now(lo, hi))
            except KeyboardInterrupt:
                raise
            except Exception as exc:  # noqa: BLE001
                done = store.finished_instances()
                raise StudyFailed(
                    one_line(
                        f"batch [{lo}, {hi}) failed again at half size "
                        f"({exc.__class__.__name__}: {exc}); {done} of "
                        f"{self.prep.design.n_instances} instances are kept in {store.path}; "
                        f"fix the cause and run 'scsg study resume {store.path}'"
                    )
                ) from exc
        return out

    # -------------------------------------------------------- references
    def run_reference(self) -> None:
        """Tolerance-free and paper-nominal gearbox at every sweep point, in a launch of
        their own (on the NumPy reference, or when no batch is left to join)."""
        import warp_scsg

        prep = self.prep
        ref = Reference.of(prep)
        kw = simulate_kwargs(prep.study.simulation, self.device, self.precision, self.cpu_workers)
        t0 = time.perf_counter()
        res = warp_scsg.simulate(prep.params, warp_scsg.InstanceInputs.from_dict(ref.arrays), **kw)
        self.profile.add("reference_alone", time.perf_counter() - t0)
        run_s = float(res.meta.get("run_seconds", 0.0))
        stats = {k: np.asarray(v) for k, v in res.stats.items()}
        with self.profile.phase("write"):
            self.store.write_reference(ref.dataset(stats, self.device, self.precision, run_s))

    def reference_with_retry(self) -> None:
        """Reference runs, retried once on a device failure (they are small)."""
        store = self.store
        for attempt in (1, 2):
            try:
                self.run_reference()
                return
            except (KeyboardInterrupt, StudyError, StoreError):
                raise
            except Exception as exc:  # noqa: BLE001
                if is_config_error(exc):
                    raise StudyError(one_line(f"simulation: {exc}")) from None
                msg = one_line(f"{exc.__class__.__name__}: {exc}")
                if attempt == 2:
                    raise StudyFailed(
                        f"the reference runs failed twice ({msg}); "
                        f"{store.finished_instances()} of {self.prep.design.n_instances} "
                        f"instances are kept in {store.path}; fix the cause and run "
                        f"'scsg study resume {store.path}'"
                    ) from exc
                self.log.append(f"reference runs failed ({msg}); retrying once")


@dataclass(frozen=True)
class Computed:
    """A launch computed by :class:`Batches`: its ``ranges``, the global indices of its
    instances (n,), their statistics (``warp_scsg.simulate``'s ``stats``, leading axis
    n) and input arrays (leading axis n or 1)."""

    ranges: list[tuple[int, int]]
    instances: np.ndarray
    stats: dict[str, np.ndarray]
    inputs: dict[str, np.ndarray]


def _instances(ranges: list[tuple[int, int]]) -> np.ndarray:
    """The global instance indices of ``ranges``, in order (int64)."""
    return np.concatenate([np.arange(a, b, dtype=np.int64) for a, b in ranges])


@dataclass
class Reference:
    """The reference runs of a study: the tolerance-free and the paper-nominal gearbox
    at every sweep point (``cases`` x sweep points, in that order)."""

    cases: tuple[str, ...]
    n_points: int
    arrays: dict[str, np.ndarray]  #: INPUT_FIELDS, leading axis cases x points

    @property
    def n(self) -> int:
        return len(self.cases) * self.n_points

    @classmethod
    def of(cls, prep: Prepared) -> Reference:
        import warp_scsg

        P = len(prep.points)
        ts = np.array([p[0] for p in prep.points], dtype=np.float64)
        rows = {}
        for case, ctor in (
            ("error_free", warp_scsg.InstanceInputs.error_free),
            ("paper_nominal", warp_scsg.InstanceInputs.nominal),
        ):
            d = ctor(prep.params, n=1).broadcast(P).to_dict()
            d["traction_speed"] = ts.copy()
            hb = [p[1] for p in prep.points]
            if all(h is not None for h in hb):
                d["coal_hardness"] = np.array(hb, dtype=np.float64)
            rows[case] = d
        cases = tuple(rows)
        arrays = {k: np.concatenate([rows[c][k] for c in cases]) for k in INPUT_FIELDS}
        return cls(cases, P, arrays)

    def dataset(
        self, stats: dict[str, np.ndarray], device: str, precision: str, run_seconds: float
    ) -> Any:
        """The store's reference dataset of these runs' statistics."""
        import xarray as xr

        from .store import _label_coords, dims_for

        P = self.n_points
        ts = self.arrays["traction_speed"][:P]
        data = {}
        items = list(stats.items()) + [(f"in_{k}", v) for k, v in self.arrays.items()]
        for key, arr in items:
            a = np.asarray(arr)
            a = a.reshape((len(self.cases), P) + a.shape[1:])
            dims = ("case", "sweep_point", *dims_for(key.removeprefix("in_"), a.shape[2:]))
            data[key] = (dims, a)
        ds = xr.Dataset(
            data,
            coords={
                "case": np.array(self.cases),
                "sweep_point": np.arange(P, dtype=np.int32),
                "traction_speed": (("sweep_point",), ts),
                "coal_hardness": (
                    ("sweep_point",),
                    np.asarray(self.arrays["coal_hardness"][:P], dtype=np.float64),
                ),
            },
        )
        used = {dname for v in ds.variables.values() for dname in v.dims}
        ds = ds.assign_coords({k: v for k, v in _label_coords(ds.sizes).items() if k in used})
        ds.attrs.update(batch_attrs(device, precision, run_seconds))
        return ds


class Writer:
    """One thread that writes a finished batch into the store while the next batch
    runs. One write is in flight at most: :meth:`submit` and :meth:`close` wait for the
    one before, so the batches are written in the order they were computed, a write's
    error surfaces at the next batch and nothing computed is left unwritten when the run
    stops (Ctrl-C included). A write that fails (a full disk, say) stops the study
    (:class:`StudyFailed`, naming ``store`` to resume) rather than being taken for a
    failed launch."""

    def __init__(
        self, profile: StudyProfile, on_done: Callable[[Any], Any], store: StudyStore | None = None
    ):
        self.profile = profile
        self.on_done = on_done
        self.store = store
        self._ex: Any = None
        self._fut: Any = None

    def _timed(self, write: Callable[[], Any]) -> Any:
        t0 = time.perf_counter()
        try:
            return write()
        finally:
            self.profile.add("write", time.perf_counter() - t0)

    def submit(self, write: Callable[[], Any]) -> None:
        self.wait()
        if self._ex is None:
            from concurrent.futures import ThreadPoolExecutor

            self._ex = ThreadPoolExecutor(1, thread_name_prefix="scsg-store")
        self._fut = self._ex.submit(self._timed, write)

    def wait(self) -> None:
        """Wait for the write in flight; its error, if any, is raised here."""
        if self._fut is None:
            return
        fut, self._fut = self._fut, None
        t0 = time.perf_counter()
        try:
            info = fut.result()
        except (KeyboardInterrupt, StudyError, StoreError):
            raise
        except Exception as exc:  # noqa: BLE001 - the disk's or the file system's
            where = self.store.path if self.store is not None else "the store"
            raise StudyFailed(
                one_line(
                    f"writing a batch failed ({exc.__class__.__name__}: {exc}); the batches "
                    f"written before it are kept in {where}; fix the cause and run "
                    f"'scsg study resume {where}'"
                )
            ) from exc
        finally:
            self.profile.add("write_wait", time.perf_counter() - t0)
        self.on_done(info)

    def close(self) -> None:
        try:
            self.wait()
        finally:
            if self._ex is not None:
                self._ex.shutdown(wait=True)
                self._ex = None


def is_config_error(exc: BaseException) -> bool:
    import warp_scsg

    return isinstance(exc, warp_scsg.StepTooLargeError | warp_scsg.InputError | TypeError)
