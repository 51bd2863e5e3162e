"""Running a study: batches through ``warp_scsg.simulate`` into a resumable store.

:func:`run_study` starts a study into a new store, :func:`resume_study`
finishes one that was stopped (Ctrl-C, ``kill -9``, a crash, a failed
batch), :func:`replay_instance` runs one stored instance alone again (for
example in fp64 on the NumPy reference) from its kept inputs.

Every instance's inputs are a deterministic function of the study, the
parameter file and the seed entropy (:mod:`.sampling`, :mod:`.mapping`), so
which batch an instance is computed in does not change its result; resume
recomputes exactly the instances that no finished batch holds.

Batches: ``simulation.batch_size`` > 0 fixes the size; 0 sizes them to the
device: on CUDA as many instances as fit a memory budget (at most 65,536 a
launch), on the CPU and the NumPy reference batches grow until one takes
about ``target_batch_seconds`` (results do not depend on the batch size).
A batch that raises is retried once as two halves; if a half fails again the
study stops with every finished batch kept.

This module runs a study from start to end; its parts live beside it: drawing the
design (:mod:`.preparation`), computing and writing batches (:mod:`.batches`, shared
with the Dask workers of :mod:`.distributed`), a sequential study's looks
(:mod:`.looks`), replaying one instance (:mod:`.replay`) and the device names
(:mod:`warp_scsg.devices`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from warp_scsg import devices
from warp_scsg.devices import device_name, resolve_device, usable_cores

from .batches import (
    MAX_GPU_BATCH,
    Batches,
    Progress,
    Reference,
    StudyFailed,
    Writer,
    auto_batch_size,
    split_ranges,
)
from .looks import execute_sequential
from .preparation import Prepared, load_prepared, model_fingerprint, prepare
from .profile import StudyProfile
from .replay import ReplayResult, replay_instance
from .sampling import fresh_entropy
from .store import BatchInfo, StoreError, StudyStore
from .study import Study, StudyError, load_study

__all__ = [
    "StudyFailed",
    "RunReport",
    "RunOptions",
    "ReplayResult",
    "run_study",
    "resume_study",
    "replay_instance",
    "prepare",
    "Prepared",
    "resolve_device",
    "device_line",
    "auto_batch_size",
]


@dataclass
class RunReport:
    """What a run or resume did."""

    store: Path
    n_instances: int
    n_done: int
    n_computed: int  #: instances computed in this call
    n_failed: int  #: instances with status != 0 in the whole store
    batches_computed: int
    wall_seconds: float
    device: str
    log: list[str] = field(default_factory=list)
    #: where the wall time went (:class:`~warp_scsg.montecarlo.profile.StudyProfile`)
    profile: StudyProfile = field(default_factory=StudyProfile)
    #: a sequential study's stop: True when every cell is decided (or its design has
    #: failed) or holds the budget; None for a fixed-size study
    finished: bool | None = None

    @property
    def complete(self) -> bool:
        """Whether the study is done: every instance in the store, or for a sequential
        study its stopping rule met (:attr:`finished`)."""
        if self.finished is not None:
            return self.finished
        return self.n_done == self.n_instances


@dataclass(frozen=True)
class RunOptions:
    """How :func:`run_study` and :func:`resume_study` run a study (every field may be
    given as a keyword argument of either instead).

    ``device``, ``precision`` and ``batch_size`` (instances per launch, 0: sized to the
    device) override the study's settings (for a resume, the recorded ones); None keeps
    them. ``layout`` (a name of ``warp_scsg.simulate.LAYOUT_PRESETS``) replaces
    ``simulation.layout``. ``cpu_workers`` is the number of processes on the Warp CPU
    path (None: every usable core). ``progress`` shows a progress bar; ``break_lock``
    takes over a store lock left on another host. ``target_batch_seconds`` [s] is the
    wall time a self-sized CPU batch aims at; ``max_batches`` stops after that many
    batches (the store can be resumed). ``announce`` is called once, before anything
    runs, with :func:`device_line`. ``scheduler`` (``tcp://HOST:PORT``) or ``cluster``
    ("local" or "local:N") runs the batches on a Dask cluster (:mod:`.distributed`).
    """

    device: str | None = None
    precision: str | None = None
    batch_size: int | None = None
    cpu_workers: int | None = None
    progress: bool = True
    break_lock: bool = False
    target_batch_seconds: float = 30.0
    max_batches: int | None = None
    layout: str | None = None
    announce: Callable[[str], None] | None = None
    scheduler: str | None = None
    cluster: str | None = None

    @classmethod
    def of(cls, options: RunOptions | None, overrides: dict[str, Any], caller: str) -> RunOptions:
        """``options`` (default: every field's default) with the fields of
        ``overrides`` replaced; an unknown name is a TypeError naming it, as for a
        function's keyword arguments."""
        if options is not None and not isinstance(options, RunOptions):
            raise TypeError(f"{caller}(): options must be a RunOptions, got {options!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        for key in overrides:
            if key not in names:
                raise TypeError(f"{caller}() got an unexpected keyword argument {key!r}")
        return dataclasses.replace(options if options is not None else cls(), **overrides)


def device_line(device: str, cpu_workers: int | None = None) -> str:
    """One line that says which device runs a study, for the command line to print.

    ``device`` is a resolved name (:func:`resolve_device`); ``cpu_workers`` the
    processes on the Warp CPU path (None: one per usable core), as the runner
    gets them. For example "no CUDA device: running on 2 CPU cores",
    "running on cuda:0 (NVIDIA H100 80GB HBM3)", "running on 1 of 2 CPU cores".
    """
    if device.startswith("cuda"):
        name = device_name(device)
        return f"running on {device}" + (f" ({name})" if name else "")
    cores = usable_cores()
    if device == "numpy":
        return "running on the NumPy reference (fp64, 1 CPU core)"
    n = max(1, cpu_workers if cpu_workers is not None else cores)
    if n == cores:
        used = f"{n} CPU core{'s' if n != 1 else ''}"
    elif n < cores:
        used = f"{n} of {cores} CPU cores"
    else:
        used = f"{n} CPU processes on {cores} core{'s' if cores != 1 else ''}"
    try:
        cuda = resolve_device("auto").startswith("cuda")
    except Exception:  # noqa: BLE001 - only the prefix depends on it
        cuda = True
    return ("running on " if cuda else "no CUDA device: running on ") + used


def _execute(
    prep: Prepared,
    store: StudyStore,
    *,
    device: str,
    precision: str,
    batch_size: int,
    cpu_workers: int | None,
    progress: bool,
    target_batch_seconds: float,
    max_batches: int | None,
    log: list[str],
    profile: StudyProfile,
    client: Any = None,
    wave: Callable[[], int | None] | None = None,
) -> tuple[int, int, bool | None]:
    """Compute every missing instance. Returns (instances computed, batches computed,
    for a sequential study whether its stopping rule is met, else None).

    With a Dask ``client`` every batch is a task on its workers
    (:mod:`.distributed`); without, they run here, one after the other.

    The reference runs join the first batch's launch (not on the NumPy reference, whose
    vectorised arithmetic is not promised bit-identical across batch compositions);
    each batch is written on a writer thread while the next one runs, and where the
    next batch's range is known (a fixed size, or CUDA) its inputs are drawn on a
    helper thread meanwhile."""
    study = prep.study
    finished = store.scan(repair=True)
    log.extend(store.log)
    store.log.clear()
    n_total = prep.design.n_instances
    done = sum(b.size for b in finished)
    missing = store.missing_ranges(finished)
    ref_pending = study.reference_runs and not store.has_reference()
    if study.statistics.sequential:
        return execute_sequential(
            prep,
            store,
            finished,
            device=device,
            precision=precision,
            batch_size=batch_size,
            cpu_workers=cpu_workers,
            progress=progress,
            max_batches=max_batches,
            ref_pending=ref_pending,
            log=log,
            profile=profile,
            client=client,
            wave=wave,
        )
    if client is not None:
        return (
            *_execute_on_cluster(
                prep,
                store,
                client,
                missing,
                done,
                device,
                precision,
                batch_size,
                progress,
                max_batches,
                ref_pending,
                finished,
                log,
            ),
            None,
        )
    workers = cpu_workers if cpu_workers is not None else (os.cpu_count() or 1)
    fixed = batch_size > 0
    size = batch_size if fixed else auto_batch_size(device, n_total - done, workers)
    bar = Progress(n_total, done, progress, study.name)
    run = Batches(prep, store, device, precision, cpu_workers, bar, profile, log)
    fuse = ref_pending and device != "numpy" and bool(missing)
    n_failed = sum(max(b.n_failed, 0) for b in finished)
    bar.postfix(failed=n_failed)
    computed = 0
    batches = 0

    def count(info: BatchInfo) -> None:
        nonlocal computed, n_failed, batches
        computed += info.size
        n_failed += info.n_failed
        batches += 1
        bar.postfix(failed=n_failed, batch=info.size)

    writer = Writer(profile, lambda infos: [count(i) for i in infos], store)
    ref = Reference.of(prep) if fuse else None
    try:
        if ref_pending and not fuse:
            run.reference_with_retry()
        queue = list(missing)
        started = 0
        while queue:
            if max_batches is not None and started >= max_batches:
                break
            launch = _take(queue, size)
            # a self-sized CPU batch's size follows the last one's time: the next range
            # is known only for a fixed size or on CUDA
            steady = fixed or device.startswith("cuda")
            ahead = _take(list(queue), size) if steady and queue else None
            t0 = time.perf_counter()
            run.launch([launch], writer, count, reference=ref, ahead=[ahead] if ahead else None)
            ref = None
            started += 1
            wall = time.perf_counter() - t0
            if not steady and wall > 0:
                rate = (launch[1] - launch[0]) / wall
                size = int(min(4096, max(workers, rate * target_batch_seconds)))
    finally:
        run.close(writer)
    return computed, batches, None


def _take(queue: list[tuple[int, int]], size: int) -> tuple[int, int]:
    """The first ``size`` instances of the first range of ``queue`` (removed from it,
    the rest of that range put back first)."""
    a, b = queue.pop(0)
    stop = min(b, a + size)
    if stop < b:
        queue.insert(0, (stop, b))
    return a, stop


def _execute_on_cluster(
    prep: Prepared,
    store: StudyStore,
    client: Any,
    missing: list[tuple[int, int]],
    done: int,
    device: str,
    precision: str,
    batch_size: int,
    progress: bool,
    max_batches: int | None,
    ref_pending: bool,
    finished: list[BatchInfo],
    log: list[str],
) -> tuple[int, int]:
    """The batches of ``missing`` as tasks of a Dask cluster (:mod:`.distributed`)."""
    from . import distributed as dd

    study = prep.study
    n_total = prep.design.n_instances
    n_workers = max(len(client.scheduler_info().get("workers", {})), 1)
    if batch_size > 0:
        size = batch_size
    elif device.startswith("cuda"):
        size = MAX_GPU_BATCH
    else:
        # a few tasks per worker, so that a lost worker costs little and the last ones
        # finish together
        size = max(1, min(4096, math.ceil((n_total - done) / (4 * n_workers))))
    ranges = split_ranges(missing, size)
    if max_batches is not None:
        ranges = ranges[:max_batches]
    hist = prep.history_instances
    bar = Progress(n_total, done, progress, study.name)
    counts = {"computed": 0, "batches": 0, "failed": sum(max(b.n_failed, 0) for b in finished)}
    bar.postfix(failed=counts["failed"])

    def on_batch(info: BatchInfo) -> None:
        counts["computed"] += info.size
        counts["batches"] += 1
        counts["failed"] += info.n_failed
        bar.postfix(failed=counts["failed"], batch=info.size)

    try:
        dd.execute(
            prep,
            store,
            client,
            ranges,
            device=device,
            precision=precision,
            history=hist,
            reference=ref_pending,
            bar=bar,
            on_batch=on_batch,
            log=log,
        )
    finally:
        bar.close()
    return counts["computed"], counts["batches"]


# ------------------------------------------------------------------ public
def _require_store_packages() -> None:
    """Refuse up front when the store's packages are missing (before anything runs).
    They are looked for, not imported: a run imports xarray at its first write and zarr
    only where a store is read or a Dataset needs xarray's own Zarr writer, a second of
    imports off the way to the first launch. (A package that is there but does not
    import fails at the first write, with its ImportError; the store stays, to be
    resumed once it imports.)"""
    import sys
    from importlib.util import find_spec

    for mod in ("xarray", "zarr"):
        held = sys.modules.get(mod, False)
        if held is not False:
            found = held is not None  # imported already, or blocked (None)
        else:
            try:
                found = find_spec(mod) is not None
            except (ImportError, ValueError):
                found = False
        if not found:
            raise StoreError(
                f"the result store needs the '{mod}' package, which is not installed "
                f"(pip install {mod})"
            )


def _check_layout(layout: object) -> None:
    """A ``layout=`` argument of run/resume: None or a name of LAYOUT_PRESETS
    (``warp_scsg.simulate.check_layout_name``), refused as a StudyError."""
    from warp_scsg.simulate import check_layout_name

    if layout is None:
        return
    try:
        check_layout_name(layout)  # type: ignore[arg-type]
    except ValueError as exc:
        raise StudyError(str(exc)) from None  # one message, the API's


def _as_study(study: Study | str | os.PathLike[str]) -> Study:
    if isinstance(study, Study):
        return study
    return load_study(study)


def run_study(
    study: Study | str | os.PathLike[str],
    out: str | os.PathLike[str],
    options: RunOptions | None = None,
    **overrides: Any,
) -> RunReport:
    """Run a study (a :class:`Study` or a path to its TOML file) into a new store ``out``.

    ``scheduler`` (a Dask scheduler's address, ``tcp://HOST:PORT``) or ``cluster``
    ("local" or "local:N") runs every batch as a task of a Dask cluster
    (:mod:`.distributed`; the extra ``warp-scsg[distributed]``); the workers resolve
    ``device`` ("auto": their GPU, else one CPU core each).

    ``device``, ``precision``, ``batch_size`` override the study's settings; ``layout``
    (a name of ``warp_scsg.simulate.LAYOUT_PRESETS``) replaces ``simulation.layout`` in
    the study the store records, so that a resume runs the same kernel;
    ``cpu_workers`` is the number of processes on the Warp CPU path (None: all
    cores). ``max_batches`` stops after that many batches (the store can be
    resumed). ``announce`` is called once, before anything runs, with
    :func:`device_line` (the command line prints it). Raises :class:`StudyError`
    for a bad study, :class:`StoreError` for an unusable store,
    :class:`StudyFailed` when a batch fails twice.

    The settings are the fields of :class:`RunOptions`: given as ``options``, as
    keyword arguments (``run_study(study, out, device="cpu")``), or both (the keyword
    arguments replace the fields of ``options``).
    """
    t0 = time.perf_counter()
    opts = RunOptions.of(options, overrides, "run_study")
    layout = opts.layout
    _check_layout(layout)
    st = _as_study(study)
    if layout is not None and layout != st.simulation.layout:
        st = st.replace(**{"simulation.layout": layout})
    local = opts.scheduler is None and opts.cluster is None
    if not local:
        _require_store_packages()
    if st.sampling.method == "saltelli":
        try:
            import SALib  # noqa: F401
        except ImportError:
            raise StudyError(
                "sampling.method: saltelli needs the SALib package (pip install SALib)"
            ) from None
    out_p = Path(out)
    if StudyStore.is_store(out_p):
        raise StoreError(
            f"{out_p}: already holds a study store; resume it with 'scsg study resume {out_p}' "
            "or choose another --out"
        )
    if out_p.exists() and not out_p.is_dir():
        raise StoreError(f"{out_p}: exists and is not a directory")
    if out_p.is_dir() and any(n not in ("lock", "tmp") for n in os.listdir(out_p)):
        raise StoreError(f"{out_p}: directory is not empty and is not a study store")
    entropy = st.seed if st.seed is not None else fresh_entropy()
    asked = opts.device or st.simulation.device
    device = _resolving(asked) if local else None
    prep = prepare(st, entropy=entropy)
    if device is not None:
        _kernel_ahead(device, prep, opts.precision, asked)
    client, close = _cluster(opts.scheduler, opts.cluster)
    try:
        dev = device() if device is not None else _device_for(asked, client)
        prec = "fp64" if dev == "numpy" else (opts.precision or st.simulation.precision)
        if opts.announce is not None:
            opts.announce(_run_line(client, dev, opts.cpu_workers))
        out_p.mkdir(parents=True, exist_ok=True)
        lock = StudyStore(out_p, {}).lock(opts.break_lock)
        with lock:
            if StudyStore.is_store(out_p):  # raced with another creator
                raise StoreError(f"{out_p}: another process created a store here meanwhile")
            store = StudyStore.create(out_p, _store_meta(prep, dev, prec))
            return _finish(prep, store, dev, prec, opts, t0, client)
    finally:
        close()


def _cluster(scheduler: str | None, cluster: str | None) -> tuple[Any, Callable[[], None]]:
    """A Dask client for ``scheduler`` or ``cluster``, or (None, a no-op) for neither."""
    if scheduler is None and cluster is None:
        return None, lambda: None
    from . import distributed as dd

    return dd.connect(scheduler, cluster)


def _resolving(asked: str) -> Callable[[], str]:
    """The store's packages looked for (:func:`_require_store_packages`) and ``asked``
    resolved (:func:`resolve_device`: Warp's import and the start of its devices, a CUDA
    context included) on a helper thread while the caller draws the design; the
    returned call gives the device, or raises what either raised (a missing package
    first), before any store is created."""
    from concurrent.futures import ThreadPoolExecutor

    def work() -> str:
        _require_store_packages()
        return resolve_device(asked)

    ex = ThreadPoolExecutor(1, thread_name_prefix="scsg-device")
    try:
        fut = ex.submit(work)
    finally:
        ex.shutdown(wait=False)
    return fut.result


def _once(fn: Callable[[], int | None]) -> Callable[[], int | None]:
    """``fn``, called at most once (its value kept for the later calls)."""
    box: list[int | None] = []

    def call() -> int | None:
        if not box:
            box.append(fn())
        return box[0]

    return call


def _instances_per_wave(prep: Prepared, device: str, precision: str) -> int | None:
    """The CUDA device's instances a wave for the study's kernel, estimated from the
    device and the layout without loading the kernel (``instances_per_wave(...,
    estimate=True)``); None on the CPU, or where the estimate fails (the launch that
    follows then says why)."""
    if not device.startswith("cuda"):
        return None
    from warp_scsg.simulate import instances_per_wave

    try:
        return instances_per_wave(
            prep.params,
            device=device,
            precision=precision,
            layout=prep.study.simulation.layout,
            estimate=True,
        )
    except Exception:  # noqa: BLE001 - simulate raises it again, with its context
        return None


def _kernel_ahead(
    device: Callable[[], str], prep: Prepared, precision: str | None, asked: str = "auto"
) -> None:
    """The study's kernel made ready on a helper thread while this thread creates the
    store and draws the first launch's inputs (``warp_scsg.simulate.prepare_kernel``):
    where ``asked`` probably is one CUDA device (``devices.one_cuda_likely``), its source
    generated and imported while the CUDA driver starts; once ``device``
    (``_resolving``'s call) gives the device, the kernel loaded there (read from the
    kernel cache, or built), which the first launch waits for. A failure is left to the
    launch, which meets it again and says why."""
    import threading

    from warp_scsg.simulate import prepare_kernel

    sim = prep.study.simulation
    kw = dict(precision=precision or sim.precision, layout=sim.layout)

    def work() -> None:
        if devices.one_cuda_likely(asked):
            try:
                prepare_kernel(prep.params, **kw)
            except Exception:  # noqa: BLE001 - the launch meets it again and says why
                pass
        try:
            prepare_kernel(prep.params, device=device(), **kw)
        except Exception:  # noqa: BLE001 - the launch (or the caller's device()) reports it
            pass

    # a daemon thread: a run that stops early does not wait at exit for a kernel build
    threading.Thread(target=work, name="scsg-kernel", daemon=True).start()


def _device_for(asked: str, client: Any) -> str:
    """The device a run uses: resolved here, or for a cluster only checked (its workers
    resolve it)."""
    return _checked_device(asked) if client is not None else resolve_device(asked)


def _run_line(client: Any, device: str, cpu_workers: int | None) -> str:
    """The line announced before a run: the cluster, or this machine's device."""
    if client is None:
        return device_line(device, cpu_workers)
    from . import distributed as dd

    return dd.describe(client)


def _checked_device(device: str) -> str:
    """``device`` when the package knows the name (a StudyError naming it else); not
    resolved here (a cluster's workers resolve it)."""
    try:
        return devices.check_device_name(device)
    except ValueError as exc:
        raise StudyError(f"simulation.device: {exc}") from None


def _store_meta(prep: Prepared, device: str, precision: str) -> dict[str, Any]:
    import warp_scsg
    from warp_scsg.environment import versions

    vers = versions()
    st = prep.study
    sim = st.simulation
    p = prep.params.simulation
    return {
        "study_name": st.name,
        "study_toml": st.text(),
        "params_toml": prep.params_text,
        "seed_entropy": str(prep.design.entropy),
        "seed_from_study": st.seed is not None,
        "package_version": getattr(warp_scsg, "__version__", vers["warp-scsg"]),
        "warp_version": vers["warp-lang"],
        "versions": vers,
        "python": platform.python_version(),
        "host": platform.node(),
        "device": device,
        "precision": precision,
        "design_digest": prep.design.digest(),
        "model_fingerprint": model_fingerprint(),
        "n_instances": prep.design.n_instances,
        "n_per_point": prep.design.n_per_point,
        "n_points": prep.design.n_points,
        "sampling_method": st.sampling.method,
        "common_random_numbers": st.sampling.common_random_numbers,
        "groups": list(prep.plan.groups),
        "factors": [f.name for f in prep.plan.factors],
        "factor_groups": [f.group for f in prep.plan.factors],
        "sweep_points": [
            {"traction_speed": v, "coal_hardness": b, **d}
            for (v, b), d in zip(prep.points, st.sweep.point_designs(), strict=True)
        ],
        "design_axes": list(st.sweep.design_axes),
        "duration": sim.duration,
        "dt": p.dt if sim.dt is None else sim.dt,
        "window_start": (
            min(p.transient, 0.5 * sim.duration) if sim.window_start is None else sim.window_start
        ),
    }


def _finish(
    prep: Prepared,
    store: StudyStore,
    dev: str,
    prec: str,
    opts: RunOptions,
    t0: float,
    client: Any = None,
) -> RunReport:
    """The common tail of a run and a resume: compute what the store misses on
    ``dev`` in ``prec`` and report it (``t0``: the call's start, ``perf_counter``;
    the device's wave is estimated here, :func:`_instances_per_wave`)."""
    log: list[str] = []
    profile = StudyProfile()
    profile.add("prepare", time.perf_counter() - t0)
    bs = prep.study.simulation.batch_size if opts.batch_size is None else opts.batch_size
    computed, batches, met = _execute(
        prep,
        store,
        device=dev,
        precision=prec,
        batch_size=bs,
        cpu_workers=opts.cpu_workers,
        progress=opts.progress,
        target_batch_seconds=opts.target_batch_seconds,
        max_batches=opts.max_batches,
        log=log,
        profile=profile,
        client=client,
        wave=_once(lambda: _instances_per_wave(prep, dev, prec)),
    )
    with profile.phase("finish"):
        fin = store.scan()
    profile.wall = time.perf_counter() - t0
    return RunReport(
        store=store.path,
        n_instances=prep.design.n_instances,
        n_done=sum(b.size for b in fin),
        n_computed=computed,
        n_failed=sum(max(b.n_failed, 0) for b in fin),
        batches_computed=batches,
        wall_seconds=profile.wall,
        device=dev,
        log=log + store.log,
        profile=profile,
        finished=met,
    )


def resume_study(
    store_path: str | os.PathLike[str],
    options: RunOptions | None = None,
    **overrides: Any,
) -> RunReport:
    """Finish a stopped study: verify the store, recompute only what is missing
    (``scheduler`` / ``cluster``: on a Dask cluster, as for :func:`run_study`; a study
    started with another spread resumes to the same results).

    ``device``, ``precision``, ``batch_size`` and ``layout`` (a name of
    ``warp_scsg.simulate.LAYOUT_PRESETS``) override the recorded settings for this
    resume only. A layout changes the kernel, not the model: the batches it computes
    differ from the recorded layout's by fp32 rounding (within 1e-4 of each statistic's
    scale, tests/test_lanes.py; in fp64 within 1e-10), so a store resumed
    under another layout is no longer bit-identical to one run straight through.
    ``announce`` is called once with :func:`device_line`, as for :func:`run_study`; the
    settings are the fields of :class:`RunOptions`, as for :func:`run_study`."""
    t0 = time.perf_counter()
    opts = RunOptions.of(options, overrides, "resume_study")
    layout = opts.layout
    _check_layout(layout)
    _require_store_packages()
    store = StudyStore.open(store_path)
    client, close = None, (lambda: None)
    with store.lock(opts.break_lock) as lk:
        prep = load_prepared(store)
        if layout is not None and layout != prep.study.simulation.layout:
            prep = dataclasses.replace(
                prep, study=prep.study.replace(**{"simulation.layout": layout})
            )
        client, close = _cluster(opts.scheduler, opts.cluster)
        try:
            asked = opts.device or store.meta.get("device") or prep.study.simulation.device
            dev = _device_for(asked, client)
            prec = opts.precision or store.meta.get("precision", "fp32")
            prec = "fp64" if dev == "numpy" else prec
            if opts.announce is not None:
                opts.announce(_run_line(client, dev, opts.cpu_workers))
            rep = _finish(prep, store, dev, prec, opts, t0, client)
        finally:
            close()
        fp_then, fp_now = store.meta.get("model_fingerprint"), model_fingerprint()
        if fp_then and fp_then != fp_now and rep.n_computed:
            rep.log.insert(
                0,
                f"the model code changed since this store was started (fingerprint {fp_then} "
                f"-> {fp_now}); batches computed now may differ from earlier ones",
            )
        if lk.stale and lk.previous:
            rep.log.insert(
                0,
                f"recovered a stale lock of pid {lk.previous.get('pid')} on "
                f"{lk.previous.get('host')}",
            )
        return rep
