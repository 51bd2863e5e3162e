"""Launcher of the fused fixed-step RK4 kernel (one thread per instance, or several
lanes per instance on a GPU: :mod:`codegen_lanes`).

The time loop runs inside the kernel; the host launches it once per chunk of
steps (for progress reports and interruption), carrying state and statistics
accumulators in device arrays between chunks. Nothing of size N x steps is kept
unless histories are asked for.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
import sys
import tempfile
import time
import types
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .codegen import INPUT_NAMES, KernelSpec, generate_source
from .codegen_lanes import WARP_SIZE, generate_lane_source, tile_entries

__all__ = [
    "BatchedRK4",
    "KernelLayout",
    "KernelRun",
    "resolve_device",
    "DeviceUnavailableError",
    "kernel_source_dir",
    "DEFAULT_LANES",
    "LANE_DEFAULTS",
    "LANE_DEFAULTS_ENV",
    "lane_defaults",
    "fit_shared_memory",
    "LAYOUT_KNOBS",
    "SharedMemoryError",
]

_MODULES: dict[tuple[str, str], object] = {}

#: threads per instance where the caller does not say: on a GPU the 4-lane layout
#: (benchmarks/results/layouts_*T0650: 1.84e8 instance-steps/s against 1.25e8 for one
#: thread per instance, H100, N = 1e6, before LANE_DEFAULTS; 2 and 8 lanes slower in
#: T0555 and T0753); on the CPU one thread per instance (the lane layout runs there as
#: cooperative fibers, ~30x slower)
DEFAULT_LANES = {"cuda": 4, "cpu": 1}

#: classical RK4 tableau, low-storage form: stage s evaluates at y + c_s dt k_(s-1)
#: (valid because its A matrix is sub-diagonal with a_(s,s-1) = c_s), weights b_s
RK4_C = (0.0, 0.5, 0.5, 1.0)
RK4_B = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)


def _wp():
    import warp as wp

    if not getattr(_wp, "_init", False):
        wp.config.log_level = wp.LOG_WARNING  # no greeting or module-load lines
        cache = os.environ.get("WARP_SCSG_KERNEL_CACHE")
        if cache:
            wp.config.kernel_cache_dir = cache
        wp.init()
        _wp._init = True  # type: ignore[attr-defined]
    return wp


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


#: the lane layout's knobs where the caller leaves them None: the fastest combination
#: measured (H100, fp32, benchmarks/results/layouts_*T0753.json: 3.58e8 instance-steps/s
#: at N = 3e5 against 1.83e8 for the previous default, contiguous and none of these, in
#: the T0748 call; benchmarks/NOTES.md). stats_shared and native_publish are off for
#: their compile time, not their speed: over settled 5090-step windows on an H200
#: (window_*T1021/T1028, N = 1e6) the default ran 3.38e8, stats_shared 3.51e8,
#: native_publish 3.60e8 and both 4.25e8, but NVRTC takes 28 s and 108 s for those on a
#: 2-core CPU against 17 s (results/compile_nvrtc_cpu_*.json), and the cold 10,000-
#: instance study must stay under a minute; both are warp_scsg.simulate.LAYOUT_PRESETS
#: "throughput". (The H100 ranking of T0841, where stats_shared lost, was over short
#: windows, which favour the default.)
LANE_DEFAULTS = {
    "balance": "even",
    "rotate": True,
    "acc_shared": True,
    "y_shared": False,
    "lazy": True,
    "stats_shared": False,
    "stats_gather": False,
    "native_publish": False,
    "cache_excitation": False,
    "spread_excitation": False,
    "spread_stats": False,
    "fast_compile": False,
}
#: environment variable: a JSON object of lane knobs that replace LANE_DEFAULTS for a
#: process and its children, so that a benchmark can run a candidate layout through the
#: whole stack (the study runner included) without a code change; for measuring, not
#: for production settings (the layout that ran is in meta["layout"] either way)
LANE_DEFAULTS_ENV = "WARP_SCSG_LANE_DEFAULTS"


def lane_defaults() -> dict[str, object]:
    """:data:`LANE_DEFAULTS` with the overrides of :data:`LANE_DEFAULTS_ENV`, checked."""
    raw = os.environ.get(LANE_DEFAULTS_ENV, "").strip()
    if not raw:
        return dict(LANE_DEFAULTS)
    try:
        over = json.loads(raw)
    except ValueError as exc:
        raise ValueError(f"{LANE_DEFAULTS_ENV}: not a JSON object ({exc})") from None
    if not isinstance(over, dict):
        raise ValueError(f"{LANE_DEFAULTS_ENV}: not a JSON object: {raw!r}")
    _check_known(over, f"{LANE_DEFAULTS_ENV}: ")
    for k, v in over.items():
        kind = str if k == "balance" else bool
        if not isinstance(v, kind):
            raise ValueError(f"{LANE_DEFAULTS_ENV}: {k} must be a {kind.__name__}, got {v!r}")
    merged = {**LANE_DEFAULTS, **over, **_excitation_chain(over)}
    _check_knobs(merged, f"{LANE_DEFAULTS_ENV}: ")
    return merged


def _check_known(knobs: dict[str, object], where: str = "") -> None:
    """Every key of ``knobs`` a lane knob of :data:`LANE_DEFAULTS` (``where`` begins the
    message naming the others)."""
    unknown = sorted(set(knobs) - set(LANE_DEFAULTS))
    if unknown:
        raise ValueError(f"{where}unknown knobs {unknown}; known: {list(LANE_DEFAULTS)}")


def _excitation_chain(given: dict[str, object]) -> dict[str, bool]:
    """What the excitation knobs set in ``given`` (knob -> value; None: not set) imply
    for those it leaves: a spread brings the cache and the cache brings rotate (these
    first), rotate off takes the cache along and the cache off its spread. One rule for
    a layout's knobs, the environment's defaults and a preset's; a contradiction (a
    spread with rotate off) is left for :func:`_check_knobs` to name."""
    given = {k: v for k, v in given.items() if v is not None}
    out: dict[str, bool] = {}
    if given.get("spread_excitation"):
        out["cache_excitation"] = True
    if given.get("cache_excitation") or out.get("cache_excitation"):
        out["rotate"] = True
    if given.get("rotate") is False:
        out.setdefault("cache_excitation", False)
    if given.get("cache_excitation") is False or out.get("cache_excitation") is False:
        out.setdefault("spread_excitation", False)
    return {k: v for k, v in out.items() if k not in given}


def _check_knobs(knobs: dict[str, object], where: str = "") -> None:
    """The combinations no lane layout can be, for a layout's knobs and for the
    defaults of LANE_DEFAULTS_ENV alike (``where`` begins the message)."""
    if knobs["balance"] not in _BALANCES:
        raise ValueError(f"{where}balance must be one of {_BALANCES}, got {knobs['balance']!r}")
    if knobs["stats_shared"] and knobs["stats_gather"]:
        raise ValueError(f"{where}stats_gather and stats_shared exclude each other: choose one")
    if knobs["cache_excitation"] and not knobs["rotate"]:
        raise ValueError(f"{where}cache_excitation needs rotate (it rotates the step's angles)")
    if knobs["spread_excitation"] and not knobs["cache_excitation"]:
        raise ValueError(f"{where}spread_excitation needs cache_excitation (it spreads the cache)")


#: what the one-thread layout is (it has none of the lane knobs)
_ONE_THREAD = {
    "balance": "contiguous",
    "rotate": False,
    "acc_shared": False,
    "y_shared": False,
    "lazy": False,
    "stats_shared": False,
    "stats_gather": False,
    "native_publish": False,
    "cache_excitation": False,
    "spread_excitation": False,
    "spread_stats": False,
    "fast_compile": False,
}


_BALANCES = ("contiguous", "even", "even_elements", "lpt")


class SharedMemoryError(ValueError):
    """A lane layout's shared-memory tiles do not fit what the device allows a block."""


@dataclass(frozen=True)
class KernelLayout:
    """How the kernel maps instances onto threads (see :class:`BatchedRK4`).

    A knob left None takes :data:`LANE_DEFAULTS` for a lane layout (or what
    :data:`LANE_DEFAULTS_ENV` puts in its place, :func:`lane_defaults`); the one-thread
    layout (``lanes == 1``) refuses any lane knob set to something it is not.
    """

    lanes: int = 1
    max_registers: int | None = None
    shared_own: bool = True
    balance: str | None = None
    rotate: bool | None = None
    acc_shared: bool | None = None
    y_shared: bool | None = None
    lazy: bool | None = None
    stats_shared: bool | None = None
    stats_gather: bool | None = None
    native_publish: bool | None = None
    cache_excitation: bool | None = None
    spread_excitation: bool | None = None
    spread_stats: bool | None = None
    fast_compile: bool | None = None

    def __post_init__(self) -> None:
        fixed = _ONE_THREAD if self.lanes == 1 else lane_defaults()
        if self.stats_shared and self.stats_gather is None:
            # the gather is of the global accumulators, which stats_shared replaces
            object.__setattr__(self, "stats_gather", False)
        # a knob asked for brings what it needs, one turned off takes what needs it
        for name, value in _excitation_chain(dataclasses.asdict(self)).items():
            object.__setattr__(self, name, value)
        for name, value in fixed.items():
            given = getattr(self, name)
            if given is None:
                object.__setattr__(self, name, value)
            elif self.lanes == 1 and given != value:
                raise ValueError(f"{name}={given!r} is an option of the lane layout (lanes > 1)")
        _check_knobs(dataclasses.asdict(self))
        # a guard on the tableau the launcher passes (RK4_C): the rotation form knows
        # only the stage times 0, 1/2 and 1
        if self.rotate and not set(RK4_C) <= {0.0, 0.5, 1.0}:
            raise ValueError(f"rotate needs stage times c in {{0, 1/2, 1}}, not {RK4_C}")
        # the cache holds t + dt/2 for stages 2 and 3 and t + dt for stage 4 (and 1)
        if self.cache_excitation and tuple(RK4_C) != (0.0, 0.5, 0.5, 1.0):
            raise ValueError(f"cache_excitation needs stage times (0, 1/2, 1/2, 1), not {RK4_C}")

    def module_name(self, spec: KernelSpec, precision: str) -> str:
        """Python module name of the generated kernel (Warp's cache folders start
        ``wp_<name>``)."""
        if self.lanes == 1:
            return f"scsg_rk4_{precision}_{spec.digest()}"
        regs = f"r{self.max_registers}" if self.max_registers else ""
        own = "" if self.shared_own else "v"
        bal = "" if self.balance == "contiguous" else self.balance
        extra = "".join(
            tag
            for tag, on in (
                ("rot", self.rotate),
                ("acs", self.acc_shared),
                ("ys", self.y_shared),
                ("lz", self.lazy),
                ("st", self.stats_shared),
                ("ga", self.stats_gather),
                ("np", self.native_publish),
                ("xc", self.cache_excitation),
                ("xs", self.spread_excitation),
                ("ss", self.spread_stats),
                ("fc", self.fast_compile),
            )
            if on
        )
        return f"scsg_rk4_l{self.lanes}{regs}{own}{bal}{extra}_{precision}_{spec.digest()}"

    def shared_bytes(self, spec: KernelSpec, precision: str) -> int:
        """Shared memory a block of the kernel uses for its tiles [B] (0: one thread)."""
        if self.lanes == 1:
            return 0
        entries = tile_entries(
            spec,
            self.lanes,
            balance=self.balance,
            rotate=self.rotate,
            acc_shared=self.acc_shared,
            y_shared=self.y_shared,
            stats_shared=self.stats_shared,
            cache_excitation=self.cache_excitation,
            spread_excitation=self.spread_excitation,
            spread_stats=self.spread_stats,
        )
        real = 4 if precision == "fp32" else 8
        return sum(entries.values()) * real

    def source(self, spec: KernelSpec, precision: str) -> str:
        if self.lanes == 1:
            return generate_source(spec, precision)
        # the generator's parameters are named as this class's fields
        return generate_lane_source(spec, precision, **dataclasses.asdict(self))


#: the lane layout's knobs (KernelLayout's fields besides ``lanes``)
LAYOUT_KNOBS = tuple(f.name for f in dataclasses.fields(KernelLayout) if f.name != "lanes")


def _load_module(spec: KernelSpec, precision: str, layout: KernelLayout = KernelLayout()):
    key = (spec.digest(), precision, layout)
    if key in _MODULES:
        return _MODULES[key]
    _wp()
    name = layout.module_name(spec, precision)
    src = layout.source(spec, precision)
    mod = import_kernel_source(name, src, kernel_source_dir())
    _MODULES[key] = mod
    return mod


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
    acc_mesh: np.ndarray  #: (66, n)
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
    per = real * (141 + 66 + 40 + n_inputs_rows) + 8 * (8 + 6 + 1) + 4 + 8 + 4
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

#: default-on knobs given up, in this order, where a device's shared memory is too small
#: for the default layout's tiles (the least measured gain first)
_SHED_ORDER = ("stats_shared", "cache_excitation", "acc_shared", "rotate")


def fit_shared_memory(
    spec: KernelSpec,
    precision: str,
    lanes: int,
    knobs: dict[str, object],
    limit: int | None,
    defaults: dict[str, object] | None = None,
) -> tuple[KernelLayout, tuple[str, ...]]:
    """The layout of ``knobs`` whose tiles fit ``limit`` bytes of shared memory a block.

    A knob the caller set keeps its value; one left None that defaults on is turned off,
    in :data:`_SHED_ORDER`, until the tiles fit (returned: the layout and the knobs
    turned off). ``defaults``: knobs that stand in for :data:`LANE_DEFAULTS` where the
    caller left None (a preset): they are defaults, so they are shed like them, and one
    that excludes a knob the caller set gives way (a set ``stats_gather`` drops a
    default ``stats_shared``). ``limit`` None: no limit (the CPU). A layout that cannot
    be made to fit raises :class:`SharedMemoryError` naming the bytes it needs and what
    the device allows.
    """
    given = {k for k, v in knobs.items() if v is not None}
    _check_known(defaults or {}, "layout defaults: ")
    extra = {k: v for k, v in (defaults or {}).items() if k not in given}
    if knobs.get("stats_gather") and extra.get("stats_shared"):
        extra.pop("stats_shared")
    # a caller's excitation knob wins over a default on either side of its chain
    implied = _excitation_chain(knobs)
    extra.update({k: v for k, v in implied.items() if k in extra})
    knobs = {**knobs, **extra}
    layout = KernelLayout(lanes, **knobs)  # type: ignore[arg-type]
    dropped: list[str] = []
    if limit is None or lanes == 1:
        return layout, ()
    for name in _SHED_ORDER:
        if layout.shared_bytes(spec, precision) <= limit:
            break
        if name == "rotate" and layout.cache_excitation:
            continue  # the cache is formed by rotation
        if name == "cache_excitation" and "spread_excitation" in given and layout.spread_excitation:
            continue  # the caller's spread needs the cache
        if name not in given and getattr(layout, name):
            knobs = {**knobs, name: False}
            dropped.append(name)
            if name == "cache_excitation" and layout.spread_excitation:
                knobs["spread_excitation"] = False  # it spreads the cache
                dropped.append("spread_excitation")
            layout = KernelLayout(lanes, **knobs)  # type: ignore[arg-type]
    need = layout.shared_bytes(spec, precision)
    if need > limit:
        raise SharedMemoryError(
            f"the {lanes}-lane {precision} layout needs {need} B of shared memory a block and "
            f"the device allows {limit} B: use fewer lanes, lanes=1, or fewer shared knobs"
        )
    return layout, tuple(dropped)


class BatchedRK4:
    """The fused RK4 kernel for one model spec, precision, device and thread layout.

    ``lanes``: threads per instance (None: :data:`DEFAULT_LANES` of the device). 1 is
    one thread per instance (:mod:`codegen`);
    2..8 split each instance's state and forces over that many warps of a block
    (:mod:`codegen_lanes`), which keeps the working set in registers on a GPU. Both
    compute the same model. ``max_registers``, ``shared_own``, ``balance``, ``rotate``,
    ``acc_shared``, ``y_shared``, ``lazy``, ``stats_shared``, ``stats_gather``,
    ``native_publish``, ``cache_excitation``, ``spread_excitation``, ``spread_stats``
    and ``fast_compile`` are the lane layout's knobs
    (:func:`codegen_lanes.generate_lane_source`; None: :data:`LANE_DEFAULTS`). On the
    CPU the lane layout runs as cooperative fibers (``warp.config.enable_cpu_blocks``),
    for testing. ``defaults``: knobs in place of :data:`LANE_DEFAULTS` where the caller
    leaves None (a named preset, ``warp_scsg.simulate.LAYOUT_PRESETS``), treated as
    defaults (see :func:`fit_shared_memory`); ignored with one lane.
    """

    def __init__(
        self,
        spec: KernelSpec,
        precision: str = "fp32",
        device: str = "auto",
        lanes: int | None = None,
        max_registers: int | None = None,
        shared_own: bool = True,
        balance: str | None = None,
        rotate: bool | None = None,
        acc_shared: bool | None = None,
        y_shared: bool | None = None,
        lazy: bool | None = None,
        stats_shared: bool | None = None,
        stats_gather: bool | None = None,
        native_publish: bool | None = None,
        cache_excitation: bool | None = None,
        spread_excitation: bool | None = None,
        spread_stats: bool | None = None,
        fast_compile: bool | None = None,
        defaults: dict[str, object] | None = None,
    ):
        device = resolve_device(device)
        lanes_given = lanes is not None
        if lanes is None:
            lanes = DEFAULT_LANES["cuda" if device.startswith("cuda") else "cpu"]
        if not isinstance(lanes, int) or not 1 <= lanes <= 8:
            raise ValueError(f"lanes must be an integer 1..8, got {lanes!r}")
        self.spec = spec
        self.precision = precision
        self.lanes = lanes
        self.device = device
        self.wp = _wp()
        t0 = time.perf_counter()
        knobs = {
            "max_registers": max_registers,
            "shared_own": shared_own,
            "balance": balance,
            "rotate": rotate,
            "acc_shared": acc_shared,
            "y_shared": y_shared,
            "lazy": lazy,
            "stats_shared": stats_shared,
            "stats_gather": stats_gather,
            "native_publish": native_publish,
            "cache_excitation": cache_excitation,
            "spread_excitation": spread_excitation,
            "spread_stats": spread_stats,
            "fast_compile": fast_compile,
        }
        limit = None
        if device.startswith("cuda") and lanes > 1:
            # the opt-in maximum a block may have, less Warp's static shared memory
            limit = int(self.wp.get_device(device).max_shared_memory_per_block) - _STATIC_SMEM
        #: knobs that were turned off because their tiles do not fit this device
        self.dropped_knobs: tuple[str, ...] = ()
        try:
            self.layout, self.dropped_knobs = fit_shared_memory(
                spec, precision, lanes, knobs, limit, defaults if lanes > 1 else None
            )
        except SharedMemoryError as exc:
            if lanes_given or any(v is not None for k, v in knobs.items() if k != "shared_own"):
                raise  # the caller chose the layout: say so rather than run another
            # the device default does not fit: one thread per instance needs no tiles
            warnings.warn(
                f"{device}: {exc}; running one thread per instance", RuntimeWarning, stacklevel=2
            )
            self.lanes = lanes = 1
            self.layout, self.dropped_knobs = KernelLayout(1, max_registers), ()
        if self.dropped_knobs:
            warnings.warn(
                f"{device}: the default {lanes}-lane layout's shared tiles do not fit "
                f"{limit} B a block; running without {', '.join(self.dropped_knobs)}",
                RuntimeWarning,
                stacklevel=2,
            )
        self.module = _load_module(spec, precision, self.layout)
        with self._cpu_blocks():
            self.wp.load_module(self.module, device=self.device)
        self.compile_seconds = time.perf_counter() - t0
        self.real = np.float32 if precision == "fp32" else np.float64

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
        acc_mesh = np.zeros((66, n), dtype=real)
        acc_mesh[:22] = -np.inf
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
        d_rk_c = arr(np.array(RK4_C), real)
        d_rk_b = arr(np.array(RK4_B), real)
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
                    4,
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
