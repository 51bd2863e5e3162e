"""Rate of the fused RK4 kernel against the length of the timed window.

``benchmarks.throughput`` times every N from t = 0 over as many steps as fill its target
seconds, so a large N is timed over a short simulated span and a small N over a long
one. This measures, on one card and for the given layouts, the rate at fixed N over
several step counts, with the statistics on from step 0, on from half-way, and off,
so that a dependence of the rate on the simulated span is seen rather than guessed.

    python -m benchmarks.window --out "$OUT" --variants 4 4::ys+ga+np \
        --sizes 3e5,1e6 --steps 174,580,1700,5090

Variants are written as in ``benchmarks.layouts``; ``VARIANT@EDIT`` (diagnosis only)
times the layout's kernel with a source edit of ``EDITS`` applied, e.g.
``4::ys+ga+np@noflush``. ``--precompile`` builds the sm_90 binaries here (no GPU
needed); carry ``.wpcache``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import re
import time
from pathlib import Path
from typing import Any

from benchmarks.layouts import _resolved, _variant, agreement, agrees, save_stamped
from benchmarks.readme_table import layout_label
from benchmarks.throughput import _pool, _tile, environment

#: source edits for diagnosis: name -> (pattern, replacement, what it removes); never
#: used by the product, only to locate where the time goes
EDITS = {
    "noflush": (
        r"^(\s*)if cyc != (.+):$",
        # t, not the step counter: the statistics functions of stats_shared layouts
        # take t but not step
        r"\1if cyc != \2 and t < wp.float64(0.0):",
        "the mesh-cycle boundaries of the load sharing (no cycle ends, no flush of the "
        "per-cycle maxima); the per-step maxima stay",
    ),
    "assignexc": (
        r"^(\s*)publish_B\(TB, (excitation_base\(.*\)), tid\)$",
        r"\1wp.tile_assign(TB, wp.tile(\2), offset=(0, 0))",
        "the native publish of the per-step excitation tile (native_publish layouts): "
        "written by wp.tile_assign instead; NVRTC compiles 4::stats+np in 108 s with "
        "every exchange native and in 30 s with this one assigned (2-core CPU)",
    ),
    "assignrot": (
        r"^(\s*)publish_B\(TR, (rotation\(.*\)), tid\)$",
        r"\1wp.tile_assign(TR, wp.tile(\2), offset=(0, 0))",
        "the native publish of the once-per-launch rotation tile (native_publish "
        "layouts): written by wp.tile_assign instead, which costs nothing a step; "
        "NVRTC compiled 4::stats+np in 44 s with this one assigned against 108 s",
    ),
}


def edited_module(text: str, spec: Any) -> tuple[dict[str, Any], str, Any]:
    """Layout knobs, label and fp32 kernel module of ``text`` ('VARIANT[@EDIT]'); with an
    edit, the module is built from the layout's source with the edit applied."""
    from warp_scsg.kernels import rk4

    rk4._wp()  # the kernel cache directory is set before the edited module imports Warp
    base, _, edit = text.partition("@")
    v = _resolved(_variant(base))
    layout = rk4.KernelLayout(**v)
    label = layout_label(v)
    if not edit:
        return v, label, rk4._load_module(spec, "fp32", layout)
    if edit not in EDITS:
        raise SystemExit(f"unknown edit {edit!r} in {text!r} (known: {sorted(EDITS)})")
    pattern, repl, _ = EDITS[edit]
    src, count = re.subn(pattern, repl, layout.source(spec, "fp32"), flags=re.M)
    if count == 0:
        raise SystemExit(f"edit {edit!r} matched nothing in {label}")
    name = f"{layout.module_name(spec, 'fp32')}_{edit}"
    mod = rk4.import_kernel_source(name, src, rk4.kernel_source_dir())
    return v, f"{label} @{edit} ({count} lines)", mod


def edited_integrator(text: str, spec: Any, device: str) -> tuple[Any, dict[str, Any], str]:
    """A ``BatchedRK4`` that runs the kernel of ``text`` (see :func:`edited_module`). The
    edited module is registered under its layout's key only while the integrator is
    built, so nothing else in the process loads it."""
    from warp_scsg.kernels import rk4

    v, label, mod = edited_module(text, spec)
    key = (spec.digest(), "fp32", rk4.KernelLayout(**v))
    before = rk4._MODULES.get(key)
    rk4._MODULES[key] = mod
    try:
        integ = rk4.BatchedRK4(spec, "fp32", device, **v)
        if integ.module is not mod:
            raise RuntimeError(f"{text}: the integrator did not load the edited module")
    finally:
        if before is None:
            rk4._MODULES.pop(key, None)
        else:
            rk4._MODULES[key] = before
    return integ, v, label


#: when the statistics start: name -> window_step as a function of the step count
_WINDOWS = {
    "stats_from_0": lambda steps: 0,
    "stats_from_half": lambda steps: steps // 2,
    "stats_off": lambda steps: steps,
}


def timed(
    integ: Any,
    ki: dict,
    y0: Any,
    n: int,
    steps: int,
    window_step: int,
    *,
    dt: float,
    divergence: float,
) -> dict[str, Any]:
    """One launch of ``steps`` steps from t = 0 at ``n`` instances; kernel seconds."""
    kin, yy = _tile(ki, y0, n)
    run = integ.run(
        kin,
        yy,
        dt=dt,
        n_steps=steps,
        window_step=window_step,
        divergence=divergence,
        chunk_steps=steps,
    )
    return {
        "n": n,
        "steps": steps,
        "window_step": window_step,
        "simulated_s": steps * dt,
        "kernel_s": run.run_seconds,
        "instance_steps_per_s": n * steps / run.run_seconds,
        "ok": int((run.status == 0).sum()),
    }


def pick_layout(
    res: dict[str, Any], n: int | None = None, margin: float = 0.02, fc_within: float = 0.03
) -> str:
    """The layout flags a throughput run should take from a window study ``res``.

    The fastest variant at ``n`` instances (the largest timed, by default; its longest
    window with the statistics on from step 0) without an ``@`` edit, whose statistics
    agreed with the first variant's (:func:`benchmarks.layouts.agrees`: status and
    cycle counts equal, every accumulator within 1e-3 of its scale); its ``fc`` twin
    (its text + '+fc') instead where that is within ``fc_within`` of it (it compiles in
    seconds); and the first variant's flags (less any ``@`` edit; '' for a first
    variant of the defaults) unless it beats the first variant by more than
    ``margin``. Raises ValueError naming what is missing where the study cannot decide
    (nothing timed, no baseline row, no agreement check).
    """
    rates: dict[str, float] = {}
    agreed: dict[str, bool] = {}
    sizes = [r["n"] for v in res.get("variants", []) for r in v.get("rows", [])]
    if not sizes:
        raise ValueError("the window study timed no variant (no rows)")
    n = max(sizes) if n is None else n
    if not any("agreement_vs_first" in v for v in res["variants"]):
        raise ValueError("the window study ran without its agreement check (--check-n 0)")
    for v in res["variants"]:
        at_n = [r for r in v.get("rows", []) if r["n"] == n]
        if not at_n:
            continue
        # the longest window with the statistics on from step 0, as a study runs
        row = max(at_n, key=lambda r: (r.get("statistics") == "stats_from_0", r["steps"]))
        rates[v["variant"]] = row["instance_steps_per_s"]
        agreed[v["variant"]] = agrees(v.get("agreement_vs_first", {}))
    first = res["variants"][0]["variant"]
    if first not in rates:
        raise ValueError(f"the first variant {first!r} (the baseline) has no row at N = {n}")
    # the baseline's own flags where nothing beats it (a study may start from a preset)
    first_flags = first.partition("@")[0].partition("::")[2]
    ok = {k: x for k, x in rates.items() if "@" not in k and agreed[k]}
    if not ok:
        return first_flags
    best = max(ok, key=ok.__getitem__)
    base, _, flags = best.partition("::")
    if "fc" not in flags.split("+"):
        twin = f"{base}::{flags}+fc" if flags else f"{base}::fc"
        if twin in ok and ok[twin] > (1.0 - fc_within) * ok[best]:
            best = twin
    return best.partition("::")[2] if ok[best] > (1.0 + margin) * rates[first] else first_flags


def _latest(path: str) -> Path:
    p = Path(path)
    if p.is_dir():
        found = sorted(p.glob("window_*.json"))
        if not found:
            raise SystemExit(f"--pick: no window_*.json in {p}")
        return found[-1]
    if not p.is_file():
        raise SystemExit(f"--pick: {p} is neither a window JSON nor a folder of them")
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", default=["4"])
    ap.add_argument("--sizes", default="300000,1000000")
    ap.add_argument("--steps", default="174,580,1700,5090")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument(
        "--windows",
        default=",".join(_WINDOWS),
        help=f"when the statistics start, of {list(_WINDOWS)} (comma-separated)",
    )
    ap.add_argument(
        "--check-n",
        type=int,
        default=256,
        help="instances of each variant's agreement run against the first variant (0: none)",
    )
    ap.add_argument("--check-steps", type=int, default=3000)
    ap.add_argument("--out", default="")
    ap.add_argument("--precompile", action="store_true", help="only build the sm_90 binaries")
    ap.add_argument(
        "--pick",
        metavar="PATH",
        help="only print the layout flags of pick_layout for a window JSON (or the "
        "latest in a folder), '' for the defaults",
    )
    a = ap.parse_args()
    if a.pick:
        src = _latest(a.pick)
        try:
            print(pick_layout(json.loads(src.read_text())))
        except (ValueError, KeyError) as exc:
            raise SystemExit(f"--pick: {src}: {exc}") from exc
        return

    import warp_scsg as ws
    from warp_scsg.simulate import get_model, kernel_spec

    params = ws.load_params()
    model = get_model(params)
    spec = kernel_spec(model)
    dt = params.simulation.dt
    div = params.simulation.divergence_deflection
    ki, y0, _ = _pool(model, params)
    sizes = [int(float(s)) for s in a.sizes.split(",")]
    windows = [w for w in a.windows.split(",") if w]
    unknown = sorted(set(windows) - set(_WINDOWS))
    if unknown or not windows:
        raise SystemExit(f"--windows: unknown {unknown or windows} (known: {list(_WINDOWS)})")
    step_counts = [int(float(s)) for s in a.steps.split(",")]
    if a.precompile:
        import warp as wp

        for text in a.variants:
            t = time.perf_counter()
            _, label, mod = edited_module(text, spec)
            wp.compile_aot_module(mod, arch=90)
            print(f"{label}: {time.perf_counter() - t:.1f} s")
        return
    res: dict[str, Any] = {
        "issue": 7,
        "what": "rate of the fused RK4 kernel (fp32, full model) against the timed window",
        "date": _dt.datetime.now(_dt.UTC).isoformat(),
        "environment": environment(True, a.device),
        "dt": dt,
        "edits": {k: e[2] for k, e in EDITS.items()},
        "variants": [],
    }
    base_run = None
    # the same instances for every variant's agreement run
    check_inputs = _tile(ki, y0, a.check_n) if a.check_n > 0 else None
    for text in a.variants:
        integ, v, label = edited_integrator(text, spec, a.device)
        t = time.perf_counter()
        timed(integ, ki, y0, 1000, 50, 0, dt=dt, divergence=div)  # load and warm up
        # the module's build on this host where the kernel cache lacks it, else its load
        load_s = time.perf_counter() - t
        print(f"{text:24s} loaded (compiled if not cached) and warmed up in {load_s:.1f} s")
        row: dict[str, Any] = {
            **v,
            "variant": text,
            "label": label,
            "load_and_warmup_s": load_s,
            "rows": [],
        }
        if check_inputs is not None:
            # a layout or a compiler setting must not change the numbers beyond
            # rounding (an @ edit may, on purpose)
            run = integ.run(
                *check_inputs,
                dt=dt,
                n_steps=a.check_steps,
                window_step=a.check_steps // 3,
                divergence=div,
                chunk_steps=a.check_steps,
            )
            base_run = run if base_run is None else base_run
            row["agreement_vs_first"] = agreement(base_run, run)
            print(f"{'':24s} agreement vs first: {row['agreement_vs_first']}", flush=True)
        for n in sizes:
            for steps in step_counts:
                for name in windows:
                    window = _WINDOWS[name]
                    t = time.perf_counter()
                    r = timed(integ, ki, y0, n, steps, window(steps), dt=dt, divergence=div)
                    r["statistics"] = name
                    r["wall_s"] = time.perf_counter() - t
                    row["rows"].append(r)
                    print(
                        f"{text:24s} N={n:>8d} steps={steps:>6d} "
                        f"{name:16s} {r['instance_steps_per_s']:.3e}",
                        flush=True,
                    )
        res["variants"].append(row)
        save_stamped(res, a.out, "window")
        del integ
    path = save_stamped(res, a.out, "window")
    if path:
        print("wrote", path)


if __name__ == "__main__":
    main()
