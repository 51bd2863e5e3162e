"""Compile the CUDA kernels ahead of time into a kernel cache that travels to the GPU.

The GPU machine compiles with NVRTC on its own CPU; precompiling here (no GPU
needed) and carrying the cache makes the first launch there a cache hit.

    WARP_SCSG_KERNEL_CACHE=$PWD/.wpcache python -m benchmarks.precompile [--arch 90]

then carry ``.wpcache`` in the device call and export the same variable there.
``--carry-to DIR`` then copies every entry of the cache into ``DIR`` without its
generated ``.cu`` source (about 1.7 MB of the 2 MB an fp32 4-lane entry takes): Warp
loads a cached module from its binary and ``.meta`` alone, and a device call carries
64 MiB at most.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import time
from pathlib import Path

import warp_scsg as ws
from warp_scsg.kernels.rk4 import DEFAULT_LANES, KernelLayout, _load_module, _wp
from warp_scsg.simulate import get_model, kernel_spec


def copy_for_carry(cache: str | os.PathLike[str], dest: str | os.PathLike[str]) -> int:
    """Copy each kernel-cache entry's binaries and ``.meta`` (not its ``.cu`` source, nor
    Warp's half-built ``_p<pid>_t<tid>`` folders) from ``cache`` into ``dest``; returns
    the bytes copied."""
    total = 0
    for entry in sorted(Path(cache).glob("*/*")):
        if not entry.is_dir() or re.search(r"_p\d+_t\d+$", entry.name):
            continue
        files = [f for f in entry.iterdir() if f.suffix in (".meta", ".cubin", ".ptx", ".o", ".so")]
        if not any(f.suffix == ".meta" for f in files):
            continue
        out = Path(dest) / entry.parent.name / entry.name
        out.mkdir(parents=True, exist_ok=True)
        for f in files:
            shutil.copy2(f, out / f.name)
            total += f.stat().st_size
    return total


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", type=int, default=90, help="CUDA architecture (90 = Hopper)")
    ap.add_argument("--params", default=None, help="gearbox TOML (default: the paper's)")
    ap.add_argument("--precision", nargs="+", default=["fp32", "fp64"])
    ap.add_argument("--carry-to", default=None, help="then copy the cache, less sources, here")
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
    if a.carry_to:
        n = copy_for_carry(os.environ["WARP_SCSG_KERNEL_CACHE"], a.carry_to)
        print(f"copied {n / 2**20:.1f} MiB of binaries and metadata to {a.carry_to}")


if __name__ == "__main__":
    main()
