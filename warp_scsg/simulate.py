"""The batched simulation API: ``simulate(params, inputs, ...) -> SimulationResult``.

Backends: the Warp kernel (``device="auto" | "cpu" | "cuda:N"``, fp32 or fp64) and
the fp64 NumPy reference (``device="numpy"``). All of them compute the same
statistics (docs/contracts.md). Warp's CPU kernels run on one thread, so on the CPU
the instances are sharded over processes (``cpu_workers``).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from .assembly import Model, build_model, dof
from .devices import (
    check_device_name,
    device_free_bytes,
    device_ids,
    device_name,
    host_map,
    host_threads,
    resolve_device,
    usable_cores,
)
from .excitation import N_STATE, W_DOFS, Prepared, prepare
from .inputs import InstanceInputs
from .kernels.variants import LAYOUTS as _LAYOUTS
from .kernels.variants import KernelVariant
from .modal import StepTooLargeError, max_stable_dt
from .motor import MotorModel
from .params import GearboxParams
from .reference import _histories_from_rows, final_statistics, run_reference

if TYPE_CHECKING:
    from .kernels.codegen import KernelSpec

__all__ = [
    "check_device_name",
    "resolve_device",
    "device_ids",
    "device_free_bytes",
    "device_name",
    "source_fingerprint",
    "simulate",
    "SimulationResult",
    "HistoryRequest",
    "kernel_spec",
    "StepTooLargeError",
    "stability_limit",
    "instances_per_wave",
    "prepare_kernel",
    "prepare_start",
    "PreparedStart",
    "LAYOUT_PRESETS",
    "check_layout_name",
]

#: named layouts of the 4-lane GPU kernel for ``simulate(layout=...)`` and a study's
#: ``simulation.layout``: name -> its generation flags (the table
#: ``kernels.variants.LAYOUTS`` itself; what each knob does:
#: ``kernels.codegen_lanes.generate_lane_source``). Both integrate the same model: in
#: fp64 both match one thread per instance within 1e-10, in fp32 "throughput" differs
#: from "default" by rounding, within 1e-4 of each statistic's scale
#: (tests/test_lanes.py). They trade compile time against speed:
#:
#: - "default": native stores of the coordinate and force exchange tiles; it compiles
#:   in tens of seconds, so a cold study of thousands of instances is not dominated by
#:   the build;
#: - "throughput": the statistics in a shared tile (every statistic of the meshes and
#:   the load sharing, updated in place), every exchange tile stored natively, and the
#:   excitation cached once a step and spread over the lanes: faster, for minutes of
#:   NVRTC build (kept in the kernel cache).
#:
#: Their measured rates and build times: docs/performance.md.
LAYOUT_PRESETS: dict[str, KernelVariant] = _LAYOUTS


@dataclass(frozen=True)
class HistoryRequest:
    """Keep decimated histories of ``instances`` (indices), one record every ``every`` steps."""

    instances: tuple[int, ...]
    every: int = 10

    def __post_init__(self) -> None:
        if self.every < 1:
            raise ValueError("HistoryRequest.every must be >= 1")
        object.__setattr__(self, "instances", tuple(int(i) for i in self.instances))


@dataclass
class SimulationResult:
    stats: dict[str, np.ndarray]
    histories: dict[str, np.ndarray] | None
    history_time: np.ndarray | None
    meta: dict = field(default_factory=dict)
    final_state: np.ndarray | None = None  #: (n, 141)


def check_layout_name(layout: str) -> str:
    """``layout`` when it is a name of :data:`LAYOUT_PRESETS`, else a ValueError naming
    it and the names."""
    if not isinstance(layout, str) or layout not in LAYOUT_PRESETS:
        raise ValueError(f"layout must be one of {sorted(LAYOUT_PRESETS)}, got {layout!r}")
    return layout


def source_fingerprint() -> str:
    """sha256 (16 hex digits) of the model's source: warp_scsg and its kernels."""
    import hashlib
    from pathlib import Path

    from . import kernels

    h = hashlib.sha256()
    for root in (Path(__file__).parent, Path(kernels.__file__).parent):
        for f in sorted(root.glob("*.py")):
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


@lru_cache(maxsize=8)
def _model_cached(text: str) -> Model:
    from .params import loads_params

    return build_model(loads_params(text))


_MODEL_LOCK = threading.Lock()


def get_model(params: GearboxParams) -> Model:
    """The assembled model of ``params``, built once per parameter text (threads that ask
    for it at once wait for the one that builds it, rather than building it again)."""
    if params.source_text:
        with _MODEL_LOCK:
            return _model_cached(params.source_text)
    return build_model(params)


def stability_limit(params: GearboxParams, inputs: InstanceInputs | None = None) -> float:
    """Largest admissible dt [s] for these parameters (and the inputs' stiffness scales)."""
    model = get_model(params)
    scale = 1.0
    if inputs is not None:
        scale = max(
            float(
                np.max(inputs.mesh_stiffness_scale) * max(1.0, np.max(inputs.mesh_harmonic_scale))
            ),
            float(np.max(inputs.bearing_stiffness_scale)),
            1.0,
        )
    return max_stable_dt(model, scale)


def instances_per_wave(
    params: GearboxParams,
    *,
    device: str = "auto",
    precision: str = "fp32",
    layout: str = "default",
    lanes: int | None = None,
    estimate: bool = False,
) -> int | None:
    """Instances of this gearbox the device integrates at once [-] (its SMs x the blocks
    of the kernel an SM holds x the instances a block), or None on the CPU, the NumPy
    reference and several CUDA devices (whose workers load their own kernels). A launch
    of more runs in waves, the last one part-full and nearly as long as a full one, so a
    caller that splits its instances into launches may give the part-wave a launch of
    its own. Loads (builds on first use) the kernel that :func:`simulate` then reuses
    with the same arguments (as :func:`prepare_kernel` with a device does); with
    ``estimate`` it loads nothing and counts the blocks an SM holds from the layout's
    tiles at the 255 registers a thread of every lane build
    (``kernels.rk4.estimated_instances_per_wave``; one thread per instance: None)."""
    from .kernels.rk4 import LANES, BatchedRK4, estimated_instances_per_wave

    check_layout_name(layout)
    dev = resolve_device(device)
    if not dev.startswith("cuda") or "," in dev:
        # several devices run in worker processes, each with its own share and kernel
        return None
    spec = kernel_spec(get_model(params))
    if estimate:
        return estimated_instances_per_wave(
            spec, precision, dev, layout, LANES if lanes is None else lanes
        )
    integ = BatchedRK4(spec, precision, dev, lanes=lanes, layout=layout)
    return integ.instances_per_wave()


def prepare_kernel(
    params: GearboxParams,
    *,
    precision: str = "fp32",
    layout: str = "default",
    device: str | None = None,
) -> None:
    """Make ready the CUDA kernel that :func:`simulate` of ``params`` with this
    ``precision`` and ``layout`` loads. Without ``device``: its source generated and
    imported, with no device started, so that a caller may do it on a helper thread
    while the CUDA driver starts (Warp's import and initialisation); with a CUDA
    ``device``: loaded there too (its device code built, or read from the kernel cache),
    so that the first launch waits for nothing. Does nothing that :func:`simulate` would
    not do; on the CPU, the NumPy reference and several devices, a ``device`` loads
    nothing (their workers load their own kernels)."""
    from .kernels.rk4 import LANES, BatchedRK4, prepare_source

    check_layout_name(layout)
    spec = kernel_spec(get_model(params))
    if device is None:
        prepare_source(spec, precision, LANES, layout)
        return
    dev = resolve_device(device)
    if dev.startswith("cuda") and "," not in dev:
        BatchedRK4(spec, precision, dev, layout=layout)


def kernel_spec(model: Model) -> KernelSpec:
    """The :class:`warp_scsg.kernels.codegen.KernelSpec` of a model."""
    from .excitation import RING_MEMBERS
    from .kernels.codegen import KernelSpec
    from .kinematics import kinematics
    from .pitch import pitch_layout

    p = model.params
    pl = pitch_layout(model)
    motor = MotorModel(p.motor)
    kin = kinematics(p, 1.0)
    pin_index = {int(e): k for k, e in enumerate(model.pin_elements.reshape(-1))}
    return KernelSpec(
        n_state=N_STATE,
        w_dofs=tuple(int(d) for d in W_DOFS),
        ro_u=dof("ro", 2),
        c4_u=dof("c4", 2),
        inv_mass=tuple(float(x) for x in 1.0 / model.mass),
        phi=tuple(float(x) for x in model.phi_rigid),
        el_dofs=tuple(e.dofs for e in model.elements),
        el_coef=tuple(e.coef for e in model.elements),
        el_k=tuple(e.k for e in model.elements),
        el_c=tuple(e.c for e in model.elements),
        el_mesh=tuple(e.mesh for e in model.elements),
        el_bearing=tuple(e.kind in ("bearing", "planet_bearing") for e in model.elements),
        el_pin=tuple(pin_index.get(i, -1) for i in range(model.n_elements)),
        mesh_stage=tuple(m.stage for m in model.meshes),
        mesh_kmean=tuple(m.k_mean for m in model.meshes),
        mesh_ksin=tuple(tuple(float(x) for x in m.k_sin) for m in model.meshes),
        mesh_kcos=tuple(tuple(float(x) for x in m.k_cos) for m in model.meshes),
        mesh_channels=tuple(tuple(int(c) for c in m.channels) for m in model.meshes),
        mesh_backlash=tuple(float(m.backlash) for m in model.meshes),
        # only where a bearing has a clearance: a linear model keeps its kernel key
        el_clearance=(
            tuple(float(e.clearance) for e in model.elements)
            if any(e.clearance > 0 for e in model.elements)
            else ()
        ),
        ste_harmonics=p.ste.n_harmonics,
        mesh_ovality=tuple(m.members[0] in RING_MEMBERS for m in model.meshes),
        mesh_pitch=tuple(
            tuple((sl.row, sl.teeth, sl.angle, sl.sense, sl.gain) for sl in pair)
            for pair in pl.slots
        ),
        stage_freq_per_rpm=tuple(float(x) for x in kin.mesh_frequencies),
        channel_freq_per_rpm=tuple(float(x) for x in kin.channel_frequencies()),
        r_ro=model.radius["ro"],
        r_c4=model.radius["c4"],
        n_picks=p.drum.picks_per_line * p.drum.n_lines,
        drum_harmonics=p.drum.n_harmonics,
        pole_pairs=p.motor.pole_pairs,
        L_m=p.motor.L_m,
        R_s=p.motor.R_stator,
        R_r=p.motor.R_rotor,
        L_s=p.motor.L_stator,
        L_r=p.motor.L_rotor,
        omega_e=motor.omega_e,
        u_q=motor.u_q,
        B_inv=tuple(tuple(float(x) for x in row) for row in np.linalg.inv(motor.B())),
    )


#: instances one host thread prepares at once: ``excitation.initial_state`` solves the
#: static equilibrium in blocks of this many, so blocks cut at its multiples give every
#: instance the very solve of one call over all of them
PREPARE_BLOCK = 2048


def prepare_instances(model: Model, inputs: InstanceInputs, start: str) -> Prepared:
    """``excitation.prepare`` (operating point, excitation, initial state) of every
    instance. Above one :data:`PREPARE_BLOCK` the blocks run on host threads, one per
    usable core (NumPy's batched solves release the GIL), and join in order: the same
    arrays, bit for bit, as one call (``tests/test_montecarlo_run.py``), in a fraction of
    its time on a many-core host while a large batch waits for its launch."""
    n = inputs.n
    blocks = [(a, min(a + PREPARE_BLOCK, n)) for a in range(0, n, PREPARE_BLOCK)]
    threads = host_threads(len(blocks))
    if threads <= 1:
        return prepare(model, inputs, start)

    def one(block: tuple[int, int]) -> Prepared:
        return prepare(model, inputs.take(slice(*block)), start)

    parts = host_map(one, blocks, threads, "scsg-prepare")
    names = [f.name for f in dataclasses.fields(Prepared) if f.name != "n"]
    return Prepared(
        n=sum(p.n for p in parts),
        **{k: np.concatenate([getattr(p, k) for p in parts]) for k in names},
    )


def kernel_inputs(prep: Prepared) -> dict[str, np.ndarray]:
    """Per-instance arrays in the kernel's (rows, n) layout."""
    n = prep.n
    return {
        "omega0": prep.omega0[None, :],
        "k_scale": prep.k_scale.T,
        "kh_scale": prep.kh_scale.T,
        "e0": prep.e0.T,
        "e_sin": prep.e_sin.reshape(n, -1).T,
        "e_cos": prep.e_cos.reshape(n, -1).T,
        "r_sin": prep.r_sin.reshape(n, -1).T,
        "r_cos": prep.r_cos.reshape(n, -1).T,
        "o_sin": prep.o_sin.reshape(n, -1).T,
        "o_cos": prep.o_cos.reshape(n, -1).T,
        "pitch_table": prep.pitch_table.T,
        "pin": prep.pin_offset.reshape(n, -1).T,
        "bearing_scale": prep.bearing_scale[None, :],
        "vscale": prep.voltage_scale[None, :],
        "drum_mean": prep.drum_mean[None, :],
        "drum_a": prep.drum_a.T,
        "drum_b": prep.drum_b.T,
    }


def _stats_from_kernel(run, prep: Prepared) -> dict[str, np.ndarray]:
    """The kernel's accumulator rows (codegen layout) through :func:`final_statistics`."""
    am = run.acc_mesh.astype(np.float64)
    lsc = run.acc_lsc.astype(np.float64)
    sc = run.acc_scalar
    stats = final_statistics(
        count=sc[0],
        f_max=am[:22].T,
        f_sum=am[22:44].T,
        f_sq=am[44:66].T,
        separated=am[66:88].T,
        impacts=np.floor(0.5 * am[88:110]).T,
        f_min=am[110:132].T,
        i_sq=sc[1],
        te_sum=sc[2],
        te_sq=sc[3],
        te_min=sc[4],
        te_max=sc[5],
        speed_sum=sc[6],
        td_sum=sc[7],
        H=lsc[16:20].T.reshape(-1, 2, 2),
        Hsum=lsc[20:24].T.reshape(-1, 2, 2),
        hsum=lsc[24:40].T.reshape(-1, 2, 2, 4),
        ncyc=run.acc_cycle[4:6].T.astype(np.float64),
        nominal_force=prep.nominal_force,
    )
    stats["status"] = run.status.astype(np.int32)
    stats["fail_step"] = run.fail_step.astype(np.int64)
    return stats


@dataclass(frozen=True, eq=False)
class PreparedStart:
    """What :func:`simulate` computes before its launch, computed ahead
    (:func:`prepare_start`): the operating point, excitation and initial state of every
    instance of ``inputs``, for ``params`` and ``start``."""

    params: GearboxParams
    inputs: InstanceInputs
    start: str
    prepared: Prepared

    def check(self, params: GearboxParams, inputs: InstanceInputs, start: str) -> None:
        """Raise ValueError unless this was prepared for these very objects and start."""
        if self.params is not params or self.inputs is not inputs or self.start != start:
            raise ValueError(
                "prepared: made by prepare_start for other params, inputs or start than "
                "this simulate call's"
            )


def prepare_start(
    params: GearboxParams, inputs: InstanceInputs, *, start: str = "equilibrium"
) -> PreparedStart:
    """The operating point, excitation and initial state of every instance of
    ``inputs`` (``start`` as for :func:`simulate`), for ``simulate(params, inputs,
    start=start, prepared=...)``: a caller may compute them on another thread while an
    earlier launch runs. The same arrays, bit for bit, as the call would compute."""
    return PreparedStart(params, inputs, start, prepare_instances(get_model(params), inputs, start))


def simulate(
    params: GearboxParams,
    inputs: InstanceInputs,
    *,
    duration: float | None = None,
    dt: float | None = None,
    window_start: float | None = None,
    device: str = "auto",
    precision: str = "fp32",
    history: HistoryRequest | None = None,
    progress: Callable[[int, int], None] | None = None,
    start: str = "equilibrium",
    cpu_workers: int | None = 1,
    chunk_steps: int = 20000,
    lanes: int | None = None,
    layout: str = "default",
    prepared: PreparedStart | None = None,
) -> SimulationResult:
    """Run every instance of ``inputs`` and return window statistics (docs/contracts.md).

    ``duration`` [s] and ``dt`` [s] default to the parameter file's; ``window_start`` [s]
    to its start-up transient. ``device``: "auto", "cpu", "cuda:N" or "numpy" (fp64
    reference), "cuda:I,J,..." or "all" (every CUDA device of the host, else the CPU):
    several devices run one kept worker process each, on a contiguous share of the
    instances (an instance's numbers do not depend on which card of a kind ran it).
    ``cpu_workers``: processes for the Warp CPU path (None: one per usable core;
    worker processes are spawned, so a calling script needs an ``if __name__ ==
    "__main__":`` guard; the study runner and the CLI use every core). ``lanes``: threads
    per instance of the Warp kernel, 1 or 4 (None: 4 on a GPU, 1 on the CPU, where the
    4-lane kernel runs as cooperative fibers, for tests; docs/gpu.md). ``layout``: the
    named form of the 4-lane kernel, a name of :data:`LAYOUT_PRESETS` (one thread per
    instance has none, so it does not apply there); a card whose shared memory a block
    is too small for it runs the next smaller form (throughput -> default -> one
    thread), with a RuntimeWarning. ``meta["layout"]`` is what ran: its ``lanes``,
    ``name`` and knobs. ``prepared``: :func:`prepare_start` of these ``params``,
    ``inputs`` and ``start``, computed beforehand (for example on another thread while an
    earlier launch runs), in place of the one this call would compute; several CUDA
    devices and the CPU path over several processes prepare in their workers and do not
    use it.
    """
    check_layout_name(layout)
    if prepared is not None:
        prepared.check(params, inputs, start)
    if lanes is not None:
        from .kernels.rk4 import check_lanes

        check_lanes(lanes)
    sim = params.simulation
    duration = sim.duration if duration is None else float(duration)
    dt = sim.dt if dt is None else float(dt)
    window_start = (
        min(sim.transient, 0.5 * duration) if window_start is None else float(window_start)
    )
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt}")
    if not 0.0 <= window_start < duration:
        raise ValueError(f"window_start must lie in [0, duration), got {window_start}")
    if precision not in ("fp32", "fp64"):
        raise ValueError(f"precision must be 'fp32' or 'fp64', got {precision!r}")
    limit = stability_limit(params, inputs)
    if dt > limit:
        raise StepTooLargeError(
            f"dt = {dt:.3g} s is above the RK4 stability bound {limit:.3g} s of the highest "
            "natural frequency; use a smaller dt"
        )
    n_steps = int(round(duration / dt))
    window_step = int(round(window_start / dt))
    model = get_model(params)
    n = inputs.n

    def initial() -> Prepared:
        """The operating point, excitation and initial state: ``prepared``'s, else made
        here."""
        if prepared is not None:
            return prepared.prepared
        return prepare_instances(model, inputs, start)

    hidx = np.array(history.instances if history else [], dtype=int)
    if hidx.size and (hidx.min() < 0 or hidx.max() >= n):
        raise ValueError(f"history instances must lie in [0, {n})")
    meta = {
        "device": device,
        "precision": "fp64" if device == "numpy" else precision,
        "dt": dt,
        "n_steps": n_steps,
        "window_step": window_step,
        "duration": duration,
        "window_start": window_start,
        "stability_limit_dt": limit,
    }
    if device == "numpy":
        stats, hist, ht, y = run_reference(
            model,
            initial(),
            dt=dt,
            n_steps=n_steps,
            window_step=window_step,
            history_instances=hidx if hidx.size else None,
            history_every=history.every if history else 0,
            progress=progress,
        )
        return SimulationResult(stats, hist, ht, meta, y)

    from .kernels.rk4 import ONE_THREAD, BatchedRK4, resolve_device

    dev = resolve_device(device)
    meta["device"] = dev
    ids = device_ids(dev)
    workers = cpu_workers if cpu_workers is not None else usable_cores()
    # several devices: one kept worker process per device, each seeing only its own card
    # (CUDA_VISIBLE_DEVICES); the CPU: one kept process per core; each process
    # integrates a contiguous share of the instances
    shard_cpu = dev == "cpu" and workers > 1 and n > 1 and lanes in (None, 1)
    if len(ids) > 1 or shard_cpu:
        from ._shard import run_sharded

        extra: dict = {}
        if shard_cpu:
            meta["lanes"] = 1
            meta["layout"] = ONE_THREAD.describe()
        else:
            extra = dict(devices=ids, lanes=lanes, layout=layout, chunk_steps=chunk_steps)
        return run_sharded(
            params,
            inputs,
            len(ids) if ids else workers,
            duration=duration,
            dt=dt,
            window_start=window_start,
            precision=precision,
            start=start,
            progress=progress,
            meta=meta,
            history=tuple(int(h) for h in hidx),
            history_every=history.every if history else 0,
            **extra,
        )
    # one process on one device: the instances are prepared here (a shard's worker
    # prepares its own share)
    prep = initial()
    integ = BatchedRK4(kernel_spec(model), precision, dev, lanes=lanes, layout=layout)
    meta["lanes"] = integ.lanes
    meta["layout"] = integ.layout.describe()
    slots = np.full(n, -1, dtype=np.int32)
    slots[hidx] = np.arange(hidx.size)
    every = history.every if history else 0
    n_records = (n_steps + every - 1) // every if every else 0
    run = integ.run(
        kernel_inputs(prep),
        prep.y0.T.copy(),
        dt=dt,
        n_steps=n_steps,
        window_step=window_step,
        divergence=params.simulation.divergence_deflection,
        hist_slot=slots,
        hist_every=every,
        n_records=n_records,
        chunk_steps=chunk_steps,
        progress=progress,
    )
    stats = _stats_from_kernel(run, prep)
    meta["compile_seconds"] = run.compile_seconds
    meta["run_seconds"] = run.run_seconds
    hist = ht = None
    if every and hidx.size:
        ht = np.arange(n_records) * every * dt
        rows = run.hist[: hidx.size].astype(np.float64)
        hist = _histories_from_rows(rows, ht, model, prep, hidx)
    return SimulationResult(stats, hist, ht, meta, run.state.T.astype(np.float64))
