"""What bounds the Warp kernel: the card's ceilings, the kernel's occupancy, and the
rate with parts of its memory traffic taken away.

- :func:`ceilings`: the bandwidth of a large device-to-device copy and the fp32
  arithmetic peak of an FMA-chain kernel, both measured on the card at hand;
- :func:`occupancy` (``warp_scsg.kernels.rk4``'s): an sm_90 SM's theoretical occupancy
  from a kernel's registers and shared memory, and the local memory its resident
  threads hold;
- :func:`kernel_properties`: the hot kernel's registers and local memory (CUDA only)
  with that occupancy;
- :func:`bound_evidence`: the rate at one N with the statistics off and with every input
  shared, against the baseline;
- :func:`achieved`: a rate as FLOP/s and modelled DRAM bytes/s against the ceilings.

This module has no ``from __future__ import annotations``: Warp reads the FMA kernel's
annotations as objects.
"""

import functools
import math
import time
from typing import Any

import numpy as np

from benchmarks.warp_rate import warp_rate
from warp_scsg.kernels.rk4 import _SM_THREADS, _wp, occupancy

__all__ = ["achieved", "bound_evidence", "ceilings", "kernel_properties", "occupancy"]


@functools.lru_cache(maxsize=1)
def _fma_kernel() -> Any:
    """A Warp kernel of 8 independent fp32 FMA chains, unrolled 8 times a loop step."""
    wp = _wp()

    @wp.kernel(module="unique")
    def fma_peak(out: wp.array(dtype=wp.float32), n_iter: int, a: float, b: float):
        i = wp.tid()
        x0 = float(i) * 1.0e-9
        x1 = x0 + 0.1
        x2 = x0 + 0.2
        x3 = x0 + 0.3
        x4 = x0 + 0.4
        x5 = x0 + 0.5
        x6 = x0 + 0.6
        x7 = x0 + 0.7
        for _k in range(n_iter):
            for _u in range(8):  # unrolled: 64 independent FMAs per iteration
                x0 = x0 * a + b
                x1 = x1 * a + b
                x2 = x2 * a + b
                x3 = x3 * a + b
                x4 = x4 * a + b
                x5 = x5 * a + b
                x6 = x6 * a + b
                x7 = x7 * a + b
        out[i] = x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7

    return fma_peak


def ceilings(device: str) -> dict[str, Any]:
    """Measured ceilings of this card: D2D copy bandwidth and fp32 FMA throughput."""
    wp = _wp()
    d = wp.get_device(device)
    out: dict[str, Any] = {}
    # --- bandwidth: a large device-to-device copy (read + write)
    free = d.free_memory if d.is_cuda else 2**30  # the CPU device reports none
    n = int(min(2**28, 0.2 * free / 8))  # up to 1 GiB per array
    src = wp.zeros(n, dtype=wp.float32, device=device)
    dst = wp.empty(n, dtype=wp.float32, device=device)
    wp.copy(dst, src)
    wp.synchronize_device(device)
    reps = 10
    t0 = time.perf_counter()
    for _ in range(reps):
        wp.copy(dst, src)
    wp.synchronize_device(device)
    dt_ = time.perf_counter() - t0
    out["copy_bytes_per_rep"] = 2 * 4 * n
    out["dram_bandwidth_B_per_s"] = 2 * 4 * n * reps / dt_
    del src, dst
    # --- fp32 arithmetic: FMA chains, many threads per SM
    k = _fma_kernel()
    threads = max(d.sm_count, 1) * _SM_THREADS * 4
    res = wp.zeros(threads, dtype=wp.float32, device=device)
    t0 = time.perf_counter()
    wp.launch(k, dim=threads, inputs=[res, 4, 0.999999, 1.0e-6], device=device)
    wp.synchronize_device(device)
    out["fma_kernel_first_launch_s"] = time.perf_counter() - t0  # includes its compile
    n_iter = 4096 if d.is_cuda else 64  # the CPU device runs the threads one by one
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        wp.launch(k, dim=threads, inputs=[res, n_iter, 0.999999, 1.0e-6], device=device)
        wp.synchronize_device(device)
        best = min(best, time.perf_counter() - t0)
    flops = 2.0 * 64 * n_iter * threads
    out["fp32_fma_flops_per_s"] = flops / best
    out["fma_threads"] = threads
    out["fma_check"] = float(res.numpy()[:4].sum())  # keeps the result alive
    try:
        props = wp.get_cuda_kernel_properties(k, device)
        out["fma_kernel_registers"] = props.get("register_count")
    except Exception:  # noqa: BLE001
        pass
    out["note"] = (
        "bandwidth: wp.copy of a float32 array (bytes read + written); arithmetic: "
        "8 independent FMA chains x 8 unrolled per loop iteration, 2 FLOPs per FMA, best of 3"
    )
    return out


# ------------------------------------------------------------------ Warp kernel
def kernel_properties(integ: Any, device: str) -> dict[str, Any]:
    """Warp's CUDA properties of the loaded kernel ``integ`` (a ``BatchedRK4``) on
    ``device``: registers, local memory per thread, ..., with the occupancy they allow
    in the block the launcher uses and the layout that ran."""
    wp = _wp()
    props = dict(wp.get_cuda_kernel_properties(integ.module.integrate, device))
    props["occupancy_estimate"] = integ.occupancy_estimate()
    props["layout"] = integ.layout.describe()
    return props


def bound_evidence(
    integ: Any,
    ki: dict,
    y0: np.ndarray,
    n: int,
    *,
    dt: float,
    divergence: float,
    min_steps: int = 100,
) -> dict[str, Any]:
    """Rate at one N with the statistics off, and with every input shared (one column),
    each over at least ``min_steps`` steps."""
    kw = {"dt": dt, "divergence": divergence, "target_s": 1.0, "min_steps": min_steps}
    base = warp_rate(integ, ki, y0, n, **kw)
    nostats = warp_rate(integ, ki, y0, n, stats=False, **kw)
    shared = warp_rate(integ, ki, y0, n, shared_inputs=True, **kw)
    r0 = base["instance_steps_per_s"]
    return {
        "n": n,
        "baseline": base,
        "statistics_off": nostats,
        "inputs_shared": shared,
        "speedup_statistics_off": nostats["instance_steps_per_s"] / r0,
        "speedup_inputs_shared": shared["instance_steps_per_s"] / r0,
        "note": "statistics off removes the per-step accumulator traffic (~0.8 kB/step); "
        "shared inputs make every per-instance input read an L1 hit. Little change in "
        "either means the kernel is not bound by that DRAM traffic",
    }


def achieved(rate: float, ops: dict, ceil: dict) -> dict[str, Any]:
    """Achieved FLOP/s and modelled DRAM bytes/s at ``rate`` against the measured ceilings."""
    f32 = rate * ops["fp32_flops_per_step"]
    bm = ops["bytes_model"]
    out: dict[str, Any] = {
        "instance_steps_per_s": rate,
        "fp32_flops_per_s": f32,
        "fp64_flops_per_s": rate * ops["fp64_flops_per_step"],
        "dram_B_per_s_model_min": rate * bm["per_step_min"],
        "dram_B_per_s_model_max": rate * bm["per_step_max"],
    }
    peak = ceil.get("fp32_fma_flops_per_s")
    bw = ceil.get("dram_bandwidth_B_per_s")
    if peak:
        out["fp32_fraction_of_peak"] = f32 / peak
    if bw:
        out["dram_fraction_of_bw_min"] = out["dram_B_per_s_model_min"] / bw
        out["dram_fraction_of_bw_max"] = out["dram_B_per_s_model_max"] / bw
    return out
