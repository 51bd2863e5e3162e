"""Launcher of the fused fixed-step RK4 kernel (one thread per instance, or 4 lanes per
instance on a GPU in a named layout: :mod:`codegen_lanes`).

The time loop runs inside the kernel; the host launches it once per chunk of
steps (for progress reports and interruption), carrying state and statistics
accumulators in device arrays between chunks. Nothing of size N x steps is kept
unless histories are asked for.
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
import sys
import tempfile
import threading
import time
import types
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .codegen import INPUT_NAMES, MESH_STAT_ROWS, KernelSpec
from .tableau import RK4, RK4_B, RK4_C
from .variants import (
    LANES,
    LAYOUTS,
    ONE_THREAD,
    ONE_THREAD_NAME,
    VARIANTS,
    WARP_SIZE,
    KernelVariant,
    check_lanes,
    lane_layout,
    named_variant,
)

__all__ = [
    "BatchedRK4",
    "KernelLayout",
    "KernelRun",
    "KernelVariant",
    "resolve_device",
    "DeviceUnavailableError",
    "kernel_source_dir",
    "DEFAULT_LANES",
    "LANES",
    "LAYOUTS",
    "ONE_THREAD",
    "ONE_THREAD_NAME",
    "RK4_B",
    "RK4_C",
    "VARIANTS",
    "check_lanes",
    "fit_layout",
    "occupancy",
    "prepare_source",
    "estimated_instances_per_wave",
]

_MODULES: dict[tuple[str, str], object] = {}
#: one thread of a process generates, imports and loads a kernel module at a time (a
#: caller may load a kernel on a helper thread while another thread needs it)
_LOAD_LOCK = threading.RLock()

#: an sm_90 SM (H100, H200): registers, resident threads and blocks, the shared memory it
#: gives its blocks [B], the register allocation granule a warp, Warp's default block
_SM_REGS = 65536
_SM_THREADS = 2048
_SM_BLOCKS = 32
_SM_SMEM = 228 * 1024
_REG_ALLOC_UNIT = 256
_BLOCK_DIM = 256


def occupancy(
    registers: int, local_bytes: int, block_dim: int = _BLOCK_DIM, shared_bytes: int = 0
) -> dict[str, Any]:
    """Theoretical occupancy of an sm_90 SM from a kernel's register count, its local
    memory a thread [B] and the shared memory a block uses [B] (228 KB a SM, 1 KB of it
    reserved per block)."""
    warps_per_block = math.ceil(block_dim / 32)
    regs_per_warp = math.ceil(max(registers, 1) * 32 / _REG_ALLOC_UNIT) * _REG_ALLOC_UNIT
    blocks_regs = _SM_REGS // (regs_per_warp * warps_per_block)
    blocks_smem = _SM_SMEM // (shared_bytes + 1024) if shared_bytes else _SM_BLOCKS
    blocks = min(blocks_regs, blocks_smem, _SM_THREADS // block_dim, _SM_BLOCKS)
    threads = blocks * block_dim
    return {
        "block_dim": block_dim,
        "shared_bytes_per_block": shared_bytes,
        "blocks_per_sm_by_registers": blocks_regs,
        "blocks_per_sm_by_shared": blocks_smem,
        "blocks_per_sm": blocks,
        "threads_per_sm": threads,
        "occupancy": threads / _SM_THREADS,
        "local_bytes_resident_per_sm": threads * local_bytes,
        "note": "H100 SM: 65536 registers, 2048 threads, 256 KB L1/shared; the local "
        "memory of the resident threads beyond what L1 holds goes to L2/DRAM",
    }


#: threads per instance where the caller does not say: on a GPU the 4-lane layout
#: (faster than one thread per instance, and than 2 or 8 lanes: docs/performance.md);
#: on the CPU one thread per instance (the lane layout runs there as cooperative
#: fibers, far slower)
DEFAULT_LANES = {"cuda": LANES, "cpu": 1}

#: set (to "1") by the first process that initialises Warp and finds no CUDA device;
#: the processes it starts inherit it and initialise Warp without repeating the
#: driver warning (:func:`_init_quiet`)
NO_CUDA_ENV = "WARP_SCSG_NO_CUDA"

#: what Warp's native library prints to stderr at init where it finds no CUDA driver
_NO_DRIVER_LINE = "Could not find or load the NVIDIA CUDA driver"


_WP_LOCK = threading.Lock()


def _wp():
    import warp as wp

    if getattr(_wp, "_init", False):
        return wp
    with _WP_LOCK:  # one thread initialises Warp (a caller may start it on a helper)
        _wp_init(wp)
    return wp


def _wp_init(wp: types.ModuleType) -> None:
    if not getattr(_wp, "_init", False):
        wp.config.log_level = wp.LOG_WARNING  # no greeting or module-load lines
        cache = os.environ.get("WARP_SCSG_KERNEL_CACHE")
        if cache:
            wp.config.kernel_cache_dir = cache
        if os.environ.get(NO_CUDA_ENV) == "1":
            _init_quiet(wp)
        else:
            wp.init()
            if wp.get_cuda_device_count() == 0:
                os.environ[NO_CUDA_ENV] = "1"  # for the worker processes started after this
        _wp._init = True  # type: ignore[attr-defined]


def _init_quiet(wp: types.ModuleType) -> None:
    """``wp.init()`` with Warp's no-CUDA-driver line left out of stderr: the native
    library writes it with ``fprintf(stderr, ...)`` whatever the log level, so file
    descriptor 2 goes to a temporary file for the call, and whatever else was written
    there is passed on to stderr."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
    kept = [x for x in text.splitlines(keepends=True) if _NO_DRIVER_LINE not in x]
    if kept:
        sys.stderr.write("".join(kept))


class DeviceUnavailableError(RuntimeError):
    """A CUDA device was asked for where Warp sees none (or not that one)."""


#: the device names the kernels run on ("cuda" alone: Warp's default CUDA device)
DEVICE_NAME = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")


def check_device_name(device: str) -> str:
    """``device`` when it is a name of :data:`DEVICE_NAME` (no device is queried), else
    a ValueError naming it."""
    if not isinstance(device, str) or not DEVICE_NAME.match(device):
        raise ValueError(f"unknown device {device!r} (use 'auto', 'cpu' or 'cuda:N')")
    return device


def resolve_device(device: str = "auto") -> str:
    """ "auto" -> the first CUDA device if there is one, else "cpu"; a CUDA device that
    is not there is a :class:`DeviceUnavailableError`, a malformed name a ValueError."""
    check_device_name(device)
    wp = _wp()
    n_cuda = wp.get_cuda_device_count()
    if device == "auto":
        return "cuda:0" if n_cuda > 0 else "cpu"
    if device.startswith("cuda"):
        if n_cuda == 0:
            raise DeviceUnavailableError(
                f"device {device!r} requested but no CUDA device is available (use cpu or auto)"
            )
        index = int(device.partition(":")[2] or 0)
        if index >= n_cuda:
            raise DeviceUnavailableError(
                f"device {device!r} requested but there are only {n_cuda} CUDA devices "
                f"(cuda:0 to cuda:{n_cuda - 1})"
            )
    return device


def kernel_source_dir() -> Path:
    """Where generated kernel modules are written (``WARP_SCSG_SOURCE_CACHE`` or a temp dir)."""
    d = os.environ.get("WARP_SCSG_SOURCE_CACHE") or os.path.join(
        tempfile.gettempdir(), "warp_scsg_kernels"
    )
    p = Path(d)
    p.mkdir(parents=True, exist_ok=True)
    return p


#: the named variant of ``lanes`` threads an instance and a layout name (the spelling of
#: :func:`variants.named_variant` that older callers use): ``KernelLayout(1)``,
#: ``KernelLayout(LANES, "throughput")``
KernelLayout = named_variant


def fit_layout(
    spec: KernelSpec, precision: str, layout: KernelVariant, limit: int | None
) -> KernelVariant:
    """``layout`` if its tiles fit ``limit`` bytes of shared memory a block (None: no
    limit, the CPU), else the first smaller named layout that does: the layouts before
    it in :data:`LAYOUTS` (throughput -> default), then one thread per instance (no
    tiles). A variant that is not a named layout (a measurement form) has no smaller
    form: where it does not fit, a ValueError."""
    if limit is None or layout.lanes == 1 or layout.shared_bytes(spec, precision) <= limit:
        return layout
    if layout.name not in LAYOUTS:
        # running a named layout instead would time or compute something else under
        # the variant's name
        raise ValueError(
            f"the variant {layout.name!r} needs {layout.shared_bytes(spec, precision)} B of "
            f"shared memory a block and the device allows {limit} B"
        )
    names = list(LAYOUTS)
    for name in names[: names.index(layout.name) + 1][::-1]:
        if LAYOUTS[name].shared_bytes(spec, precision) <= limit:
            return LAYOUTS[name]
    return ONE_THREAD


def _load_module(
    spec: KernelSpec, precision: str, layout: KernelVariant = ONE_THREAD, init: bool = True
):
    key = (spec.digest(), precision, layout)
    if key in _MODULES:
        return _MODULES[key]
    if init:
        _wp()
    else:
        import warp  # noqa: F401 - the module's decorators need Warp imported, not started
    name = layout.module_name(spec, precision)
    src = layout.source(spec, precision, RK4)
    mod = import_kernel_source(name, src, kernel_source_dir())
    _MODULES[key] = mod
    return mod


def prepare_source(
    spec: KernelSpec, precision: str = "fp32", lanes: int = LANES, layout: str = "default"
) -> None:
    """Generate and import the kernel module that a :class:`BatchedRK4` of ``lanes``
    threads an instance and ``layout`` loads, without starting Warp's devices: the part
    of a first load that needs no device (the source, its parse by Warp's decorators),
    for a helper thread while the CUDA driver starts. The load that follows builds or
    reads the device code only. (A device whose shared memory does not hold the
    layout's tiles loads a smaller layout, generated then.)"""
    lane_layout(layout)  # a ValueError naming the layouts
    variant = named_variant(check_lanes(lanes), layout if lanes > 1 else None)
    with _LOAD_LOCK:
        _load_module(spec, precision, variant, init=False)


#: registers a thread of every 4-lane kernel build (the compiler's cap: each spills)
_LANE_REGISTERS = 255


def estimated_instances_per_wave(
    spec: KernelSpec, precision: str, device: str, layout: str = "default", lanes: int = LANES
) -> int | None:
    """Instances a CUDA ``device`` runs at once with the ``lanes``-lane ``layout`` kernel,
    estimated without loading it: its SMs x the blocks an SM holds (:func:`occupancy` at
    the 255 registers a thread that every lane build uses, and the layout's tiles) x the
    32 instances a block; None on the CPU. :meth:`BatchedRK4.instances_per_wave` gives
    the loaded kernel's own count."""
    lane_layout(layout)  # a ValueError naming the layouts
    if not device.startswith("cuda") or check_lanes(lanes) < 2:
        return None
    wp = _wp()
    variant = fit_layout(spec, precision, named_variant(lanes, layout), _shared_limit(wp, device))
    if variant.lanes < 2:
        return None
    occ = occupancy(
        _LANE_REGISTERS, 0, WARP_SIZE * variant.lanes, variant.shared_bytes(spec, precision)
    )
    return _wave(wp, device, occ, WARP_SIZE)


def _shared_limit(wp: Any, device: str) -> int | None:
    """The shared memory a block of a lane kernel may have on ``device`` [B]: the opt-in
    maximum less Warp's static shared memory; None on the CPU (no limit)."""
    if not device.startswith("cuda"):
        return None
    return int(wp.get_device(device).max_shared_memory_per_block) - _STATIC_SMEM


def _wave(wp: Any, device: str, occ: dict[str, Any], per_block: int) -> int:
    """Instances a CUDA ``device`` runs at once: its SMs x the blocks an SM holds
    (:func:`occupancy`'s ``occ``) x ``per_block`` instances a block."""
    sms = max(int(wp.get_device(device).sm_count), 1)
    return sms * max(int(occ["blocks_per_sm"]), 1) * per_block


def import_kernel_source(name: str, src: str, folder: Path) -> types.ModuleType:
    """Write generated kernel source ``src`` to ``folder/name.py`` (atomically, only if it
    changed) and import it as module ``name`` (Warp keys its kernel cache on it)."""
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(src)
        os.replace(tmp, path)
    mspec = importlib.util.spec_from_file_location(name, path)
    assert mspec is not None and mspec.loader is not None
    mod = importlib.util.module_from_spec(mspec)
    sys.modules[name] = mod
    mspec.loader.exec_module(mod)
    return mod


@dataclass
class KernelRun:
    """Raw outputs of one batched run (NumPy, leading axis rows then instances)."""

    state: np.ndarray  #: (141, n)
    acc_mesh: np.ndarray  #: (132, n): MESH_STAT_ROWS x 22 (codegen)
    acc_scalar: np.ndarray  #: (8, n)
    acc_lsc: np.ndarray  #: (40, n)
    acc_cycle: np.ndarray  #: (6, n)
    status: np.ndarray  #: (n,)
    fail_step: np.ndarray  #: (n,)
    hist: np.ndarray | None  #: (slots, records, 165)
    compile_seconds: float
    run_seconds: float


def estimate_bytes(n: int, n_inputs_rows: int, precision: str, hist_bytes: int = 0) -> int:
    """Device bytes a run of ``n`` instances allocates (state, inputs, accumulators)."""
    real = 4 if precision == "fp32" else 8
    per = real * (141 + 22 * MESH_STAT_ROWS + 40 + n_inputs_rows) + 8 * (8 + 6 + 1) + 4 + 8 + 4
    return n * per + hist_bytes


def device_free_bytes(device: str) -> int | None:
    """Free memory of a CUDA device, or available RAM for the CPU (None if unknown)."""
    wp = _wp()
    if device.startswith("cuda"):
        try:
            return int(wp.get_device(device).free_memory)
        except Exception:  # noqa: BLE001 - unknown is not an error
            return None
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


#: shared memory kept back from a block's limit besides the tiles [B]: Warp's static
#: shared memory (ptxas reports 512 B) and as much again as a margin
_STATIC_SMEM = 1024


class BatchedRK4:
    """The fused RK4 kernel for one model spec, precision, device and thread layout.

    ``lanes``: threads per instance (None: :data:`DEFAULT_LANES` of the device). 1 is
    one thread per instance (:mod:`codegen`); :data:`LANES` splits each instance's state
    and forces over that many warps of a block (:mod:`codegen_lanes`), which keeps the
    working set in registers on a GPU, in the named ``layout`` of :data:`LAYOUTS`
    (ignored with one lane, which has no named forms). Both compute the same model. On
    the CPU the lane layout runs as cooperative fibers (``warp.config.enable_cpu_blocks``),
    for testing. Where a CUDA device's shared memory a block is too small for the
    layout's tiles, the next smaller form runs (:func:`fit_layout`), with one
    RuntimeWarning; :attr:`layout` is what runs. ``layout`` may also be a
    :class:`~variants.KernelVariant` itself (the benchmarks' measurement forms,
    ``benchmarks/forms.py``), whose lane count then runs (``lanes`` None or the same).
    """

    def __init__(
        self,
        spec: KernelSpec,
        precision: str = "fp32",
        device: str = "auto",
        lanes: int | None = None,
        layout: str | KernelVariant = "default",
    ):
        if isinstance(layout, KernelVariant):
            if lanes is not None and check_lanes(lanes) != layout.lanes:
                raise ValueError(f"lanes={lanes} disagrees with the layout's {layout.lanes}")
            lanes = layout.lanes
        else:
            lane_layout(layout)  # a ValueError naming the layouts
        device = resolve_device(device)
        if lanes is None:
            lanes = DEFAULT_LANES["cuda" if device.startswith("cuda") else "cpu"]
        lanes = check_lanes(lanes)
        self.spec = spec
        self.precision = precision
        self.device = device
        self.wp = _wp()
        t0 = time.perf_counter()
        if isinstance(layout, KernelVariant):
            asked = layout
        else:
            asked = named_variant(lanes, layout if lanes > 1 else None)
        limit = _shared_limit(self.wp, device) if lanes > 1 else None
        #: the layout that runs (``asked``, or a smaller form where it does not fit)
        self.layout = fit_layout(spec, precision, asked, limit)
        if self.layout != asked:
            warnings.warn(
                f"{device}: the {lanes}-lane {asked.name!r} layout needs "
                f"{asked.shared_bytes(spec, precision)} B of shared memory a block and the "
                f"device allows {limit} B; running "
                + (
                    "one thread per instance"
                    if self.layout.lanes == 1
                    else f"the {self.layout.name!r} layout"
                ),
                RuntimeWarning,
                stacklevel=2,
            )
        self.lanes = self.layout.lanes
        # the block the launches use: Warp builds a module for each block size (on the
        # CPU, without it, for one thread a block, which no lane launch uses)
        block = WARP_SIZE * self.lanes if self.lanes > 1 else None
        lock = _BuildLock(self.layout.module_name(spec, precision), self.device)
        with _LOAD_LOCK:
            self.module = _load_module(spec, precision, self.layout)
            with self._cpu_blocks(), lock:
                self.wp.load_module(self.module, device=self.device, block_dim=block)
        self.compile_seconds = time.perf_counter() - t0
        self.real = np.float32 if precision == "fp32" else np.float64

    def occupancy_estimate(self) -> dict[str, Any] | None:
        """:func:`occupancy` of this kernel on its CUDA device: from Warp's register count
        and local memory a thread, the block the launches use (Warp's default for one
        thread per instance, one warp per lane otherwise) and the layout's shared memory a
        block. None on the CPU."""
        if not self.device.startswith("cuda"):
            return None
        props = self.wp.get_cuda_kernel_properties(self.module.integrate, self.device)
        return occupancy(
            int(props.get("register_count", 0)),
            int(props.get("local_memory_size", 0)),
            WARP_SIZE * self.lanes if self.lanes > 1 else _BLOCK_DIM,
            self.layout.shared_bytes(self.spec, self.precision),
        )

    def instances_per_wave(self) -> int | None:
        """Instances the device runs at once [-]: its SMs x the blocks of this kernel an
        SM holds (:meth:`occupancy_estimate`) x the instances a block. A launch of more
        runs in waves, the last one part-full and nearly as long as a full one. None on
        the CPU."""
        occ = self.occupancy_estimate()
        if occ is None:
            return None
        return _wave(self.wp, self.device, occ, WARP_SIZE if self.lanes > 1 else _BLOCK_DIM)

    def _cpu_blocks(self) -> _CpuBlocks:
        return _CpuBlocks(self.lanes > 1 and self.device == "cpu")

    def _launch(self, n: int, inputs: list) -> None:
        wp = self.wp
        if self.lanes == 1:
            wp.launch(self.module.integrate, dim=n, inputs=inputs, device=self.device)
            return
        # the lane kernel: 32 instances per block, one warp per lane
        with self._cpu_blocks():
            wp.launch_tiled(
                self.module.integrate,
                dim=[-(-n // WARP_SIZE)],
                inputs=[*inputs, n],
                block_dim=WARP_SIZE * self.lanes,
                device=self.device,
            )

    def run(
        self,
        inputs: dict[str, np.ndarray],
        y0: np.ndarray,
        *,
        dt: float,
        n_steps: int,
        window_step: int,
        divergence: float,
        hist_slot: np.ndarray | None = None,
        hist_every: int = 0,
        n_records: int = 0,
        chunk_steps: int = 20000,
        progress: Callable[[int, int], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> KernelRun:
        """Integrate ``n_steps`` steps of every instance.

        ``inputs[name]``: shape (rows, n or 1) for each name of ``INPUT_NAMES``;
        ``y0``: (141, n) initial state; ``hist_slot`` (n,) int, -1 for no history.
        """
        wp = self.wp
        dev = self.device
        n = y0.shape[1]
        real = self.real
        rows = sum(int(inputs[k].shape[0]) for k in INPUT_NAMES)
        hist_n = 0 if hist_slot is None else int((np.asarray(hist_slot) >= 0).sum())
        need = estimate_bytes(
            n,
            rows,
            self.precision,
            hist_n * max(n_records, 1) * (self.spec.n_state + 24) * real().nbytes,
        )
        free = device_free_bytes(dev)
        if free is not None and need > 0.9 * free:
            per = max(need // max(n, 1), 1)
            raise MemoryError(
                f"{n} instances need {need / 2**30:.2f} GiB on {dev} but {free / 2**30:.2f} GiB "
                f"are free: run them in batches of at most {int(0.9 * free // per)}"
            )

        def arr(a, dtype):
            return wp.array(np.ascontiguousarray(a, dtype=dtype), dtype=_wdt(dtype), device=dev)

        args_in = []
        for name in INPUT_NAMES:
            a = inputs[name]
            dtype = np.float64 if name == "omega0" else real
            if a.ndim != 2 or a.shape[1] not in (1, n):
                raise ValueError(f"kernel input {name}: shape {a.shape} is not (rows, 1 or {n})")
            args_in.append(arr(a, dtype))
        state = arr(y0, real)
        acc_mesh = np.zeros((22 * MESH_STAT_ROWS, n), dtype=real)
        acc_mesh[:22] = -np.inf
        acc_mesh[110:132] = np.inf
        acc_scalar = np.zeros((8, n))
        acc_scalar[4] = np.inf
        acc_scalar[5] = -np.inf
        acc_cycle = np.zeros((6, n), dtype=np.int64)
        acc_cycle[:2] = -1
        d_mesh = arr(acc_mesh, real)
        d_scalar = arr(acc_scalar, np.float64)
        d_lsc = arr(np.zeros((40, n)), real)
        d_cycle = arr(acc_cycle, np.int64)
        d_status = wp.zeros(n, dtype=wp.int32, device=dev)
        d_fail = wp.full(n, -1, dtype=wp.int64, device=dev)
        slots = np.full(n, -1, dtype=np.int32) if hist_slot is None else hist_slot.astype(np.int32)
        d_slot = wp.array(slots, dtype=wp.int32, device=dev)
        n_slots = max(int(slots.max()) + 1, 1) if slots.size else 1
        width = self.spec.n_state + 24
        hist_np = np.full((n_slots, max(n_records, 1), width), np.nan, dtype=real)
        d_hist = arr(hist_np, real)
        # the tableau the kernel was generated for (_load_module)
        d_rk_c = arr(np.array(RK4.c), real)
        d_rk_b = arr(np.array(RK4.b), real)
        t0 = time.perf_counter()
        step = 0
        while step < n_steps:
            end = min(step + chunk_steps, n_steps)
            self._launch(
                n,
                [
                    state,
                    *args_in,
                    float(dt),
                    len(RK4.c),
                    d_rk_c,
                    d_rk_b,
                    step,
                    end,
                    window_step,
                    real(divergence),
                    d_mesh,
                    d_scalar,
                    d_lsc,
                    d_cycle,
                    d_status,
                    d_fail,
                    d_slot,
                    int(hist_every),
                    d_hist,
                ],
            )
            wp.synchronize_device(dev)
            step = end
            if progress is not None:
                progress(step, n_steps)
            if should_stop is not None and should_stop():
                raise KeyboardInterrupt("stopped by request")
        run_seconds = time.perf_counter() - t0
        return KernelRun(
            state=state.numpy(),
            acc_mesh=d_mesh.numpy(),
            acc_scalar=d_scalar.numpy(),
            acc_lsc=d_lsc.numpy(),
            acc_cycle=d_cycle.numpy(),
            status=d_status.numpy(),
            fail_step=d_fail.numpy(),
            hist=d_hist.numpy() if hist_every and n_records else None,
            compile_seconds=self.compile_seconds,
            run_seconds=run_seconds,
        )


class _BuildLock:
    """Context: an exclusive lock on the build of kernel module ``name`` for ``device``,
    shared by every process that uses this kernel source folder. Processes that need the
    same kernel at once (a study's CPU workers on a fresh cache, parallel test workers)
    then build it once: the others wait and load the binary Warp cached. Without
    ``fcntl`` (Windows) every process builds its own, as Warp alone does."""

    def __init__(self, name: str, device: str):
        self.path = kernel_source_dir() / f"{name}.{device.replace(':', '')}.lock"
        self.fd: int | None = None

    def __enter__(self) -> None:
        try:
            import fcntl
        except ImportError:
            return
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(self.fd, fcntl.LOCK_EX)

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            import fcntl

            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


class _CpuBlocks:
    """Context: Warp's cooperative CPU blocks on, for a lane kernel on the CPU."""

    def __init__(self, on: bool):
        self.on = on

    def __enter__(self) -> None:
        import warp as wp

        self.prev = wp.config.enable_cpu_blocks
        if self.on:
            wp.config.enable_cpu_blocks = True

    def __exit__(self, *exc: object) -> None:
        import warp as wp

        wp.config.enable_cpu_blocks = self.prev


def _wdt(dtype):
    import warp as wp

    return {np.float32: wp.float32, np.float64: wp.float64, np.int64: wp.int64, np.int32: wp.int32}[
        dtype
    ]
