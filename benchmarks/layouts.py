"""Thread layouts of the fused RK4 kernel, side by side on one card.

For each layout (``lanes`` threads per instance, optional register cap) this checks
the statistics against the one-thread kernel on the same random instances, then
times instance-steps per second at several N. One call on the GPU machine:

    python -m benchmarks.layouts --out "$OUT" --variants 1 4 8 8:128 4:168

``1`` is the one-thread kernel; ``L:R:flags`` is L lanes with at most R registers per
thread (R may be empty) and flags (see ``_variant``), e.g. ``4::v`` or ``4:168:lpt``.
Precompile here first (no GPU needed) with ``--precompile`` and carry ``.wpcache``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.readme_table import layout_label
from benchmarks.throughput import _pool, _tile, _wp, environment, slug, timing_window, warp_rate

#: statistics compared between layouts (relative to their scale over the pool)
_STATS = ("acc_mesh", "acc_scalar", "acc_lsc", "state")


#: layout flags: name -> (knob, value); a knob not named keeps its default (None:
#: ``LANE_DEFAULTS`` of warp_scsg.kernels.rk4)
_FLAGS = {
    "v": ("shared_own", False),
    "contig": ("balance", "contiguous"),
    "even": ("balance", "even"),
    "evel": ("balance", "even_elements"),
    "lpt": ("balance", "lpt"),
    "rot": ("rotate", True),
    "norot": ("rotate", False),
    "accs": ("acc_shared", True),
    "noaccs": ("acc_shared", False),
    "ys": ("y_shared", True),
    "noys": ("y_shared", False),
    "lazy": ("lazy", True),
    "nolazy": ("lazy", False),
    "stats": ("stats_shared", True),
    "nostats": ("stats_shared", False),
    "ga": ("stats_gather", True),
    "noga": ("stats_gather", False),
    "np": ("native_publish", True),
    "nonp": ("native_publish", False),
    "xc": ("cache_excitation", True),
    "noxc": ("cache_excitation", False),
    "xs": ("spread_excitation", True),
    "noxs": ("spread_excitation", False),
    "ss": ("spread_stats", True),
    "noss": ("spread_stats", False),
    "fc": ("fast_compile", True),
    "nofc": ("fast_compile", False),
}


def _variant(text: str) -> dict[str, Any]:
    """'L[:R[:flags]]': L lanes, at most R registers, flags joined by '+' (``_FLAGS``):
    'v' (a lane keeps its own stage and force vectors in registers), 'contig' / 'even' /
    'lpt' (the DOF partition: contiguous by work, contiguous with the state entries
    evened, balanced and scattered), 'rot' (excitation angles formed once per step and
    rotated to the stage times), 'accs' / 'ys' (the RK accumulator / step-start state in
    shared memory), 'lazy' (coordinates read just before use), 'stats' (the per-step
    statistics accumulated in shared memory during a launch), 'ga' (a lane's per-step
    statistics read into locals at once and written back after), 'np' (the exchange
    tiles written by a native snippet at compile-time offsets), 'xc' (the meshes'
    excitation formed at the two new times of a step and cached; needs 'rot'), 'xs'
    (with 'xc': each lane forms the cached excitation of an equal share of the meshes,
    not of its own), 'ss' (each lane keeps the per-step statistics of a share of even
    work, not of its own meshes), 'fc' (the CUDA build at NVRTC's --Ofast-compile=min,
    Warp's optimization level 2); 'no' + flag turns one
    off. ``4`` is the default 4-lane layout; ``4::contig+norot+noaccs+nolazy`` the one
    before LANE_DEFAULTS."""
    parts = text.split(":")
    flags = [f for f in parts[2].split("+") if f] if len(parts) > 2 else []
    unknown = sorted(set(flags) - set(_FLAGS))
    if unknown:
        raise SystemExit(f"unknown layout flags {unknown} in {text!r} (known: {sorted(_FLAGS)})")
    out: dict[str, Any] = {
        "lanes": int(parts[0]),
        "max_registers": int(parts[1]) if len(parts) > 1 and parts[1] else None,
    }
    for f in flags:
        knob, value = _FLAGS[f]
        out[knob] = value
    return out


def _resolved(v: dict[str, Any]) -> dict[str, Any]:
    """Every knob of the layout ``v`` names, defaults filled in."""
    from warp_scsg.kernels.rk4 import KernelLayout

    return dataclasses.asdict(KernelLayout(**v))


def flags_of(v: dict[str, Any]) -> str:
    """The ``--layout`` flags of ``benchmarks.throughput`` that give layout ``v``: its
    lane knobs that differ from LANE_DEFAULTS, as '+'-joined ``_FLAGS`` names."""
    from warp_scsg.kernels.rk4 import LANE_DEFAULTS

    out = []
    for knob, default in LANE_DEFAULTS.items():
        if knob in v and v[knob] != default:
            out.append(next(f for f, kv in _FLAGS.items() if kv == (knob, v[knob])))
    return "+".join(out)


#: the largest max |other - base| / max |base| of any accumulator (and the final state)
#: for a layout to count as computing the first layout's numbers: fp32 rounding carried
#: through a run reached 1.03e-4 in the kept runs (a cached excitation, session 14)
AGREEMENT_TOL = 1e-3


def agrees(agree: dict[str, Any]) -> bool:
    """Whether an ``agreement_vs_first`` record (:func:`agreement`) says the layout
    computes the first layout's numbers: status and cycle counts equal and every
    relative difference within :data:`AGREEMENT_TOL`. A record without either equality
    (a file before the check) does not agree."""
    return bool(
        agree.get("status_equal", False)
        and agree.get("cycles_equal", False)
        and all(x <= AGREEMENT_TOL for x in agree.values() if isinstance(x, float))
    )


def best_flags(path: str | Path, n: int) -> str:
    """Flags (:func:`flags_of`) of the fastest layout at ``n`` instances in a layouts
    JSON, among the 4-lane layouts without a register cap, with ``shared_own`` (what
    ``--layout`` can express) and whose statistics agreed with the first layout's
    (:func:`agrees`)."""
    res = json.loads(Path(path).read_text())
    best, rate = None, -1.0
    for v in res["variants"]:
        if v["lanes"] != 4 or v.get("max_registers"):
            continue
        if not agrees(v.get("agreement_vs_first", {})):
            continue
        if not v.get("shared_own", True):
            continue  # not a LANE_DEFAULTS knob: --layout cannot give it
        for r in v["rates"]:
            if r["n"] == n and r["instance_steps_per_s"] > rate:
                best, rate = v, r["instance_steps_per_s"]
    if best is None:
        raise SystemExit(
            f"{path}: no 4-lane layout timed at N = {n} that agreed with the first and "
            "that --layout can express"
        )
    return flags_of(best)


def agreement(base: Any, other: Any) -> dict[str, float]:
    """max |other - base| / max |base| per accumulator (finite entries)."""
    out = {}
    for name in _STATS:
        x = getattr(base, name).astype(float)
        y = getattr(other, name).astype(float)
        fin = np.isfinite(x) & np.isfinite(y)
        scale = np.abs(x[fin]).max() if fin.any() else 1.0
        out[name] = float(np.abs(x - y)[fin].max() / max(scale, 1e-300)) if fin.any() else 0.0
    out["status_equal"] = bool(np.array_equal(base.status, other.status))
    out["cycles_equal"] = bool(np.array_equal(base.acc_cycle, other.acc_cycle))
    return out


def save_stamped(res: dict[str, Any], out: str, prefix: str = "layouts") -> Path | None:
    """Write ``res`` atomically to ``out/<prefix>_<card>_<date>THHMM.json`` (one file per
    run; ``out`` '' writes nothing) and return the path."""
    if not out:
        return None
    name = res["environment"].get("nvidia_smi", {}).get("name") or "gpu"
    stamp = res["date"][:16].replace(":", "")  # one file per run: 2026-12-13T0614
    path = Path(out) / f"{prefix}_{slug(str(name))}_{stamp}.json"
    os.makedirs(out, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(res, indent=1, default=str))
    os.replace(tmp, path)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", default=["1", "4", "8"])
    ap.add_argument("--sizes", default="10000,100000,300000")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--out", default="")
    ap.add_argument("--target-seconds", type=float, default=1.0)
    ap.add_argument(
        "--window-steps",
        type=int,
        help="fewest steps of every timed window (default: benchmarks.throughput's "
        "settled_steps, three periods of the slowest mesh)",
    )
    ap.add_argument("--check-n", type=int, default=512)
    ap.add_argument("--check-steps", type=int, default=3000)
    ap.add_argument(
        "--stats-off-sizes",
        default="",
        help="sizes also timed with the statistics off (what the statistics cost), e.g. 3e5",
    )
    ap.add_argument("--precompile", action="store_true", help="only build the sm_90 binaries")
    ap.add_argument(
        "--best-of",
        metavar="JSON",
        help="print the --layout flags of the fastest 4-lane layout in this result (at the "
        "largest of --sizes) and exit",
    )
    a = ap.parse_args()
    if a.best_of:
        print(best_flags(a.best_of, max(int(float(x)) for x in a.sizes.split(","))))
        return

    import warp_scsg as ws
    from warp_scsg.kernels.rk4 import BatchedRK4, KernelLayout, _load_module
    from warp_scsg.simulate import get_model, kernel_spec

    wp = _wp()
    params = ws.load_params()
    model = get_model(params)
    spec = kernel_spec(model)
    variants = [_resolved(_variant(v)) for v in a.variants]
    if a.precompile:
        for v in variants:
            t = time.perf_counter()
            mod = _load_module(spec, "fp32", KernelLayout(**v))
            wp.compile_aot_module(mod, arch=90)
            print(f"{layout_label(v)}: {time.perf_counter() - t:.1f} s")
        return
    dt = params.simulation.dt
    div = params.simulation.divergence_deflection
    win = timing_window(params, a.window_steps)
    window = win["window_steps"]
    res: dict[str, Any] = {
        "issue": 7,
        "what": "thread layouts of the fused RK4 kernel (fp32, full model, statistics on)",
        "date": _dt.datetime.now(_dt.UTC).isoformat(),
        "environment": environment(True, a.device),
        "dt": dt,
        **win,
        "variants": [],
    }
    ki, y0, _ = _pool(model, params)
    sizes = [int(float(s)) for s in a.sizes.split(",")]
    off_sizes = [int(float(s)) for s in a.stats_off_sizes.split(",") if s]
    # the same random instances for the agreement check (the first check_n of the pool)
    ck, cy = _tile(ki, y0, a.check_n)
    base_run = None
    for v in variants:
        row: dict[str, Any] = dict(v)
        t0 = time.perf_counter()
        integ = BatchedRK4(spec, "fp32", a.device, **v)
        row["load_s"] = time.perf_counter() - t0
        props = (
            dict(wp.get_cuda_kernel_properties(integ.module.integrate, a.device))
            if a.device.startswith("cuda")
            else {}  # registers and local memory are a CUDA build's
        )
        row["kernel_properties"] = props
        run = integ.run(
            ck,
            cy,
            dt=dt,
            n_steps=a.check_steps,
            window_step=a.check_steps // 3,
            divergence=div,
            chunk_steps=a.check_steps,
        )
        if base_run is None:
            base_run = run
        row["agreement_vs_first"] = agreement(base_run, run)
        for key, ns, stats, note in (
            ("rates", sizes, True, ""),
            ("rates_stats_off", off_sizes, False, ", statistics off"),
        ):
            row[key] = []
            for n in ns:
                r = warp_rate(
                    integ,
                    ki,
                    y0,
                    n,
                    dt=dt,
                    divergence=div,
                    target_s=a.target_seconds,
                    min_steps=window,
                    stats=stats,
                )
                row[key].append(r)
                print(
                    f"{layout_label(v):34s} N={n:>8d} {r['instance_steps_per_s']:.3e} "
                    f"inst-steps/s{note}",
                    flush=True,
                )
        res["variants"].append(row)
        save_stamped(res, a.out)  # after every layout: a call cut short keeps what it measured
        del integ
    print()
    print(f"{'layout':34s} {'regs':>5s} {'local B':>8s} " + " ".join(f"{n:>10d}" for n in sizes))
    for row in res["variants"]:
        p = row["kernel_properties"]
        rates = " ".join(f"{r['instance_steps_per_s']:10.3e}" for r in row["rates"])
        print(
            f"{layout_label(row):34s} {p.get('register_count', '?'):>5} "
            f"{p.get('local_memory_size', '?'):>8} {rates}"
        )
        print("   agreement vs first:", row["agreement_vs_first"])
    path = save_stamped(res, a.out)
    if path:
        print("wrote", path)


if __name__ == "__main__":
    main()
