"""Compile the CUDA kernels ahead of time into a kernel cache that travels to the GPU.

The GPU machine compiles with NVRTC on its own CPU; precompiling here (no GPU
needed) and carrying the cache makes the first launch there a cache hit.

    WARP_SCSG_KERNEL_CACHE=$PWD/.wpcache python -m benchmarks.precompile [--arch 90]

then carry ``.wpcache`` in the device call and export the same variable there.
"""

from __future__ import annotations

import argparse
import os
import time

import warp_scsg as ws
from warp_scsg.kernels.rk4 import DEFAULT_LANES, KernelLayout, _load_module, _wp
from warp_scsg.simulate import get_model, kernel_spec


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", type=int, default=90, help="CUDA architecture (90 = Hopper)")
    ap.add_argument("--params", default=None, help="gearbox TOML (default: the paper's)")
    ap.add_argument("--precision", nargs="+", default=["fp32", "fp64"])
    a = ap.parse_args()
    if not os.environ.get("WARP_SCSG_KERNEL_CACHE"):
        raise SystemExit("set WARP_SCSG_KERNEL_CACHE to the cache folder to fill")
    wp = _wp()
    spec = kernel_spec(get_model(ws.load_params(a.params)))
    for prec in a.precision:
        for lanes in sorted({1, DEFAULT_LANES["cuda"]}):
            t = time.perf_counter()
            out = wp.compile_aot_module(_load_module(spec, prec, KernelLayout(lanes)), arch=a.arch)
            print(f"{prec}, lanes={lanes}: {time.perf_counter() - t:.1f} s -> {out[0]}")


if __name__ == "__main__":
    main()
