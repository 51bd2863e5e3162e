"""Markdown tables for the README from the latest throughput results.

``python -m benchmarks.readme_table [--results benchmarks/results]`` prints the
tables; the latest GPU run (``throughput_*.json`` with ``"kind": "gpu"``) and the
latest CPU run (``"kind": "cpu"``, or a ``cpu_peers_*.json``) are used, each
named with its card or CPU and date.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import functools
import json
import os
from pathlib import Path
from typing import Any

__all__ = ["latest", "render", "main", "preset_of", "latest_preset_per_card"]


def _load(p: Path) -> dict[str, Any] | None:
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _date(r: dict[str, Any]) -> str:
    env = r.get("environment") or {}
    return str(env.get("date") or r.get("date") or "")


def latest(results: Path) -> dict[str, tuple[Path, dict[str, Any]] | None]:
    """Newest GPU throughput run, newest CPU run (throughput or cpu_peers file)."""
    best: dict[str, tuple[Path, dict[str, Any]] | None] = {"gpu": None, "cpu": None}
    for p in sorted(results.glob("throughput_*.json")) + sorted(results.glob("cpu_peers_*.json")):
        r = _load(p)
        if r is None:
            continue
        kind = r.get("kind", "cpu")
        if kind == "cpu" and "cpu_peers" not in r and "rows" not in r and "jax_sweep" not in r:
            continue
        cur = best.get(kind)
        if cur is None or _date(r) >= _date(cur[1]):
            best[kind] = (p, r)
    return best


def latest_gpu_per_card(results: Path) -> list[tuple[Path, dict[str, Any]]]:
    """The newest full GPU throughput run (one with the JAX comparison) of each card,
    the H100 (the issue's target card) first; a run timed over settled windows
    (``model.window_steps``) before any run timed without them, and a run of the
    package's kernel before one with its lane defaults replaced, whatever their dates."""
    best: dict[str, tuple[Path, dict[str, Any]]] = {}
    for p, r in _full_gpu_runs(results):
        card = _card(r)
        if card not in best or _rank(r) >= _rank(best[card][1]):
            best[card] = (p, r)
    return [best[c] for c in sorted(best, key=lambda c: ("H100" not in c, c))]


def _full_gpu_runs(results: Path) -> list[tuple[Path, dict[str, Any]]]:
    """Every readable GPU throughput run in ``results`` with the JAX comparison, by file
    name; a partial run (e.g. --no-jax) is kept on disk but is no table's run."""
    out = []
    for p in sorted(results.glob("throughput_*.json")):
        r = _load(p)
        if r is not None and r.get("kind") == "gpu":
            if "speedup_vs_jax_at_best" in (r.get("summary") or {}):
                out.append((p, r))
    return out


def preset_of(r: dict[str, Any]) -> str | None:
    """The name of the ``warp_scsg.simulate.LAYOUT_PRESETS`` entry (not "default") that a
    run's ``lane_defaults_override`` is, or None (no override, or one that is no preset)."""
    over = r.get("lane_defaults_override")
    if not over:
        return None
    if isinstance(over, str):
        over = json.loads(over)
    from warp_scsg.simulate import LAYOUT_PRESETS

    for name, knobs in LAYOUT_PRESETS.items():
        if name != "default" and knobs == over:
            return name
    return None


def latest_preset_per_card(results: Path) -> list[tuple[str, tuple[Path, dict[str, Any]]]]:
    """For each card, the newest full GPU run over settled windows of each named preset's
    kernel (see :func:`preset_of`), as (preset, (path, run)), the H100 first."""
    best: dict[tuple[str, str], tuple[Path, dict[str, Any]]] = {}
    for p, r in _full_gpu_runs(results):
        if window_kind(r.get("model") or {})[0] != "settled":
            continue
        name = preset_of(r)
        if name is None:
            continue
        key = (_card(r), name)
        if key not in best or _date(r) >= _date(best[key][1]):
            best[key] = (p, r)
    order = sorted(best, key=lambda k: ("H100" not in k[0], k))
    return [(k[1], best[k]) for k in order]


def _rank(r: dict[str, Any]) -> tuple[int, bool, str]:
    """Settled windows first, then windows of a fixed minimum that is shorter, then the
    package's own kernel (no lane defaults replaced for the run), then the newest."""
    order = {"settled": 2, "short": 1, "none": 0}[window_kind(r.get("model") or {})[0]]
    return (order, not r.get("lane_defaults_override"), _date(r))


@functools.cache
def _settled_now() -> int:
    """:func:`benchmarks.throughput.settled_steps` of the shipped parameters (read once:
    every run and layouts call in a table is judged against it)."""
    import warp_scsg as ws
    from benchmarks.throughput import settled_steps

    return settled_steps(ws.load_params())


def window_kind(m: dict[str, Any]) -> tuple[str, int | None, int]:
    """How a run's (or layouts call's) record ``m`` timed its windows: ('settled' | 'short'
    | 'none', its fewest steps or None, the settled count now). 'short': a fixed minimum
    below :func:`benchmarks.throughput.settled_steps` (files before ``window_settled``
    are judged against today's definition); 'none': set by the target time only."""
    need = _settled_now()
    steps = m.get("window_steps")
    if steps is None:
        return "none", None, need
    settled = m.get("window_settled", int(steps) >= need)
    return ("settled" if settled else "short"), int(steps), need


def _fmt(x: Any) -> str:
    if isinstance(x, int | float):
        if x == 0:
            return "0"
        return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.2e}"
    return "-" if x is None else str(x)


def _card(r: dict[str, Any]) -> str:
    env = r.get("environment") or {}
    smi = env.get("nvidia_smi") or {}
    return str(smi.get("name") or (env.get("warp_device") or {}).get("name") or "GPU")


def _cpu(r: dict[str, Any]) -> str:
    c = (r.get("environment") or {}).get("cpu") or r.get("cpu") or {}
    if isinstance(c, dict):
        return f"{c.get('cpu', 'CPU')} ({c.get('logical_cores', '?')} cores)"
    return str(c)


def _rows(sec: Any) -> list[dict[str, Any]]:
    if isinstance(sec, dict):
        return [r for r in sec.get("rows", []) if isinstance(r, dict)]
    return []


def _form(r: dict[str, Any]) -> str:
    f = r.get("formulation")
    return f", {f} G" if f else ""


_PEER_NAMES = {
    "warp_cpu": "Warp kernel, CPU, all cores (processes)",
    "numpy_rk4_fp64": "NumPy RK4 vectorised over instances (fp64)",
    "scipy_solve_ivp_rk45": "SciPy solve_ivp RK45 per instance (equivalent steps)",
}


def render(
    gpu: tuple[Path, dict] | None, cpu: tuple[Path, dict] | None, preset: str | None = None
) -> str:
    """The markdown text; ``preset``: the name of the layout preset the GPU run timed, for
    the headings (None: the package's default kernel)."""
    out: list[str] = []
    a = out.append
    warp_rate: dict[int, float] = {}
    best_gpu = None
    if preset:
        a(
            f'With the `{preset}` layout preset (`simulate(layout="{preset}")`, a study\'s '
            f'`[simulation] layout = "{preset}"`, `scsg study run --layout {preset}`):'
        )
        a("")
    a("Instance-steps per second (instances x RK4 steps / wall second, after compile), full")
    a("model, fp32 unless noted, dt from the parameter file, statistics accumulated every step.")
    a("")
    a("| path | device | N | instance-steps/s | Warp GPU at same N / this |")
    a("|---|---|---:|---:|---:|")
    if gpu:
        g = gpu[1]
        card = _card(g)
        for r in _rows(g.get("warp_gpu_sweep")):
            if "instance_steps_per_s" in r:
                warp_rate[int(r["n"])] = float(r["instance_steps_per_s"])
                a(f"| Warp kernel | {card} | {r['n']} | {_fmt(r['instance_steps_per_s'])} | 1 |")
        if warp_rate:
            best_gpu = max(warp_rate.values())
        for r in _rows(g.get("jax_sweep")):
            if "instance_steps_per_s" in r:
                w = warp_rate.get(int(r["n"]))
                ratio = _fmt(w / r["instance_steps_per_s"]) if w else "-"
                a(
                    f"| JAX jit(vmap(fori_loop(RK4))){_form(r)} | {card} | {r['n']} | "
                    f"{_fmt(r['instance_steps_per_s'])} | {ratio} |"
                )
    if cpu:
        c = cpu[1]
        dev = _cpu(c)
        peers = c.get("cpu_peers") if "cpu_peers" in c else c
        for r in _rows(peers):
            if "instance_steps_per_s" not in r:
                continue
            name = _PEER_NAMES.get(r.get("peer"), r.get("peer"))
            ratio = _fmt(best_gpu / r["instance_steps_per_s"]) + " (best N)" if best_gpu else "-"
            a(f"| {name} | {dev} | {r.get('n')} | {_fmt(r['instance_steps_per_s'])} | {ratio} |")
        for r in _rows(c.get("jax_sweep")):
            if "instance_steps_per_s" in r:
                a(
                    f"| JAX jit(vmap(fori_loop(RK4))){_form(r)} | {dev} | {r['n']} | "
                    f"{_fmt(r['instance_steps_per_s'])} | - |"
                )
    a("")
    if gpu:
        g = gpu[1]
        sm = g.get("summary") or {}
        t = sm.get("targets") or {}
        with_preset = f" with the `{preset}` preset" if preset else ""
        a(f"Targets of issue 7 on {_card(g)}{with_preset} ({_date(g)[:10]}, `{gpu[0].name}`):")
        a("")
        a("| target | measured | met |")
        a("|---|---|---|")
        wb = sm.get("warp_best") or {}
        # a run timed without settled windows: its large-N rates are biased up, so its
        # verdicts on the rate targets are not the kernel's
        kind, steps, need = window_kind(g.get("model") or {})
        biased = {
            "settled": "",
            "short": f" (windows of {steps} < {need} steps: may be biased up)",
            "none": " (short windows: biased up)",
        }[kind]
        if wb:
            a(
                f"| >= {_fmt(t.get('instance_steps_per_s'))} instance-steps/s | "
                f"{_fmt(wb.get('instance_steps_per_s'))} at N = {wb.get('n')} | "
                f"{'yes' if sm.get('target_rate_met') else 'no'}{biased} |"
            )
        if "speedup_vs_jax_at_best" in sm:
            a(
                f"| >= {_fmt(t.get('speedup_vs_jax'))}x the JAX peer at the same N | "
                f"{_fmt(sm['speedup_vs_jax_at_best'])}x{_ratio_n(sm)} (min over N "
                f"{_fmt(sm.get('speedup_vs_jax_min'))}x) | "
                f"{'yes' if sm.get('target_vs_jax_met') else 'no'}{biased} |"
            )
        if "e2e_wall_s_warm_cache" in sm:
            e2e = g.get("e2e_study") or {}
            cold = sm.get("e2e_wall_s_cold_cache_estimate")
            cold_txt = f"; cold kernel cache ~{_fmt(cold)} s" if cold else ""
            n_e2e = e2e.get("n_instances", 10_000)
            dur = e2e.get("duration_s", 3.0)
            a(
                f"| {n_e2e:,} instances x {_fmt(dur)} s end to end < "
                f"{_fmt(t.get('e2e_seconds'))} s | "
                f"{_fmt(sm['e2e_wall_s_warm_cache'])} s warm kernel cache{cold_txt} "
                f"({e2e.get('path', '')}) | "
                f"{_e2e_met(sm)} |"
            )
        a("")
        facts = []
        m = g.get("model") or {}
        if kind == "settled":
            facts.append(
                f"every timed window (Warp and JAX) at least {steps} steps from t = 0 "
                f"({_fmt(1e3 * m['window_simulated_s'])} ms simulated, {need} needed: "
                "every instance flushes the load sharing of both planetary stages)"
            )
        elif kind == "short":
            facts.append(
                f"every timed window (Warp and JAX) at least {steps} steps from t = 0, fewer "
                f"than the {need} now needed for the stage-4 load-sharing flush to run in "
                "every instance: rates may be biased up a little (the default lost 3.5 % from 1700 "
                "to 3400 steps, `window_nvidia-h200_2026-12-16T0806.json`)"
            )
        else:
            facts.append(
                "timed windows set by the target time only: a large N ran few steps from "
                "t = 0, where the statistics cost less, so its rate is biased up "
                "(`benchmarks/results/window_*.json`)"
            )
        kp = g.get("kernel_properties") or {}
        if "layout" in kp:
            facts.append(f"kernel layout: {layout_label(kp['layout'])}")
        if g.get("lane_defaults_override"):
            # a candidate layout, not the package default of that commit
            facts.append(f"lane defaults replaced for this run: {g['lane_defaults_override']}")
        if "register_count" in kp:
            occ = kp.get("occupancy_estimate") or {}
            facts.append(
                f"kernel: {kp['register_count']} registers and {kp.get('local_memory_size')} B "
                f"local memory per thread ({_fmt(100 * occ.get('occupancy', 0))} % theoretical "
                "occupancy)"
            )
        wc = g.get("warp_compile") or {}
        cc = g.get("cold_compile") or {}
        if "first_load_s" in wc:
            txt = f"kernel load {_fmt(wc['first_load_s'])} s"
            txt += " (from the kernel cache)" if wc.get("first_load_was_cached") else " (compiled)"
            if "compile_s" in cc:
                txt += f", cold compile {_fmt(cc['compile_s'])} s"
            facts.append(txt)
        rows = _rows(g.get("warp_gpu_sweep"))
        per = [r["mempool_high_per_instance_B"] for r in rows if "mempool_high_per_instance_B" in r]
        if per:
            facts.append(f"GPU memory per instance (largest N): {_fmt(per[-1])} B")
        # achieved FLOP/s and DRAM against the ceilings: the summary's bound lines below
        ja = g.get("jax_agreement") or {}
        if "jax_vs_reference" in ja:
            jr = ja["jax_vs_reference"]
            facts.append(
                "JAX peer vs fp64 reference: final state "
                f"{_fmt(jr['final_state_rel']['max'])} (relative), mesh peak force "
                f"{_fmt(jr['mesh_force_max_rel'])}, LSC {_fmt(jr['H_rp_abs'])} "
                f"({'within' if ja.get('ok') else 'outside'} the kernel's tolerances)"
            )
        for f in facts:
            a(f"- {f}")
        for line in sm.get("bound") or []:
            a(f"- {line}")
        a("")
    if cpu:
        c = cpu[1]
        ja = c.get("jax_agreement") or {}
        if "jax_vs_reference" in ja:
            jr = ja["jax_vs_reference"]
            a(
                f"JAX peer on the CPU ({_cpu(c)}, {_date(c)[:10]}) against the fp64 reference, "
                f"{ja.get('n_steps')} steps: final state {_fmt(jr['final_state_rel']['max'])}, "
                f"mesh peak force {_fmt(jr['mesh_force_max_rel'])}, RMS current "
                f"{_fmt(jr['stator_current_rms_rel'])} (relative); LSC "
                f"{_fmt(max(jr[k] for k in ('H_sp_abs', 'H_rp_abs')))} (absolute)."
            )
            a("")
    src = [p for p in (gpu, cpu) if p]
    if src:
        a("Source: " + ", ".join(f"`benchmarks/results/{p[0].name}`" for p in src))
    return "\n".join(out)


def _ratio_n(sm: dict[str, Any]) -> str:
    """' at N = n' for the N of ``speedup_vs_jax_at_best``: Warp's best N where JAX ran
    there, else the largest N both ran (``benchmarks.throughput.summarize``); '' for a
    file without the per-N ratios."""
    by_n = sm.get("speedup_vs_jax_by_n") or {}
    if not by_n:
        return ""
    best = str((sm.get("warp_best") or {}).get("n"))
    return f" at N = {best if best in by_n else max(by_n, key=int)}"


def _e2e_met(sm: dict[str, Any]) -> str:
    """The end-to-end target's verdict, warm and (where estimated) cold kernel cache."""
    warm = "yes" if sm.get("target_e2e_met_warm_cache") else "no"
    if sm.get("e2e_wall_s_cold_cache_estimate") is None:
        return warm
    cold = "yes" if sm.get("target_e2e_met_cold_cache") else "no"
    return f"warm: {warm}; cold: {cold}"


def layout_label(v: dict[str, Any]) -> str:
    """A layout row in words (knobs a file predating them lacks are read as off)."""
    if v["lanes"] == 1:
        return "one thread per instance"
    words = [f"{v['lanes']} lanes"]
    # files before the shared_own option measured own vectors in registers
    if not v.get("shared_own", False):
        words.append("own vectors in registers")
    if v.get("balance", "contiguous") != "contiguous":
        words.append(f"{v['balance']} partition")
    for knob, text in (
        ("rotate", "rotated excitation"),
        ("acc_shared", "accumulator shared"),
        ("y_shared", "state shared"),
        ("lazy", "lazy reads"),
        ("stats_shared", "statistics shared"),
        ("stats_gather", "statistics gathered"),
        ("native_publish", "native publish"),
        ("cache_excitation", "excitation cached"),
        ("spread_excitation", "excitation spread"),
        ("spread_stats", "statistics spread"),
        ("fast_compile", "fast compile"),
    ):
        if v.get(knob):
            words.append(text)
    if v.get("max_registers"):
        words.append(f"at most {v['max_registers']} registers")
    return ", ".join(words)


def render_layouts(results: Path, window_s: float = 3600.0) -> str:
    """For each card, a table of its newest ``layouts_*.json`` and the ones within
    ``window_s`` before it, or ''. Compare rows within a call: each call has its own
    baseline row, and calls may come from different machine starts."""
    runs = [(p, _load(p)) for p in sorted(results.glob("layouts_*.json"))]
    runs = [(p, r) for p, r in runs if r]
    cards = sorted({_card(r) for _, r in runs}, key=lambda c: ("H100" not in c, c))
    tables = [_layouts_table([pr for pr in runs if _card(pr[1]) == c], window_s) for c in cards]
    return "\n\n".join(tables)


def _layouts_table(runs: list[tuple[Path, dict[str, Any]]], window_s: float) -> str:
    newest = max(runs, key=lambda pr: _date(pr[1]))[1]
    t_new = _dt.datetime.fromisoformat(_date(newest))

    def close(r: dict[str, Any]) -> bool:
        dt = (t_new - _dt.datetime.fromisoformat(_date(r))).total_seconds()
        return _card(r) == _card(newest) and 0 <= dt <= window_s

    picked = sorted((pr for pr in runs if close(pr[1])), key=lambda pr: _date(pr[1]))
    sizes = sorted({int(x["n"]) for _, r in picked for v in r["variants"] for x in v["rates"]})
    out = [
        f"Kernel thread layouts, {_card(newest)}, {_date(newest)[:10]}"
        " (`python -m benchmarks.layouts`; each call's statistics checked against its"
        " first layout on random instances, `agreement_vs_first` in the JSON;"
        " instance-steps/s"
        + (
            f", every window at least {min(r['window_steps'] for _, r in picked)} steps):"
            if all(window_kind(r)[0] == "settled" for _, r in picked)
            else "; windows shorter than settled, so at a large N few steps from t = 0,"
            " where the statistics cost less: biased up, and more so for some layouts"
            " than others, see `window_*.json`):"
        ),
        "",
        "| call (UTC) | layout | registers | local B | "
        + " | ".join(f"N = {n:,}" for n in sizes)
        + " |",
        "|---|---|---:|---:|" + "---:|" * len(sizes),
    ]
    for _, r in picked:
        call = _date(r)[11:16]
        for v in r.get("variants", []):
            kp = v.get("kernel_properties", {})
            by_n = {int(x["n"]): x["instance_steps_per_s"] for x in v.get("rates", [])}
            rates = " | ".join(_fmt(by_n.get(n)) for n in sizes)
            out.append(
                f"| {call} | {layout_label(v)} | {kp.get('register_count', '-')}"
                f" | {kp.get('local_memory_size', '-')} | {rates} |"
            )
    out += ["", "Source: " + ", ".join(f"`benchmarks/results/{p.name}`" for p, _ in picked)]
    return "\n".join(out)


#: the README's generated part lies between these lines
MARKERS = ("<!-- BENCHMARK-TABLE -->", "<!-- /BENCHMARK-TABLE -->")


def render_all(results: Path) -> str:
    """Every table the README shows, from the JSON files in ``results``."""
    got = latest(results)
    gpus = latest_gpu_per_card(results) or [None]
    # the CPU rows once, with the first (target) card's ratios
    parts = [
        render(gpu, got["cpu"] if k == 0 else None, preset_of(gpu[1]) if gpu else None)
        for k, gpu in enumerate(gpus)
    ]
    # the opt-in presets' runs after the default kernel's (they trade compile time for
    # speed), less any that is already a card's table run
    shown = {gpu[0] for gpu in gpus if gpu}
    parts += [
        render(gpu, None, name)
        for name, gpu in latest_preset_per_card(results)
        if gpu[0] not in shown
    ]
    lay = render_layouts(results)
    if lay:
        parts.append(lay)
    return "\n\n".join(parts)


def splice(readme: str, tables: str) -> str:
    """``readme`` with the text between :data:`MARKERS` replaced by ``tables``."""
    start, end = MARKERS
    i, j = readme.find(start), readme.find(end)
    if i < 0 or j < i:
        raise ValueError(f"the README has no {start} ... {end} block")
    return readme[: i + len(start)] + "\n" + tables.rstrip("\n") + "\n" + readme[j:]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="README tables from benchmarks/results")
    ap.add_argument("--results", default="benchmarks/results")
    ap.add_argument("--write", metavar="README", help="put the tables into this README")
    ap.add_argument(
        "--check", metavar="README", help="exit 1 if this README's tables are not the current ones"
    )
    a = ap.parse_args(argv)
    tables = render_all(Path(a.results))
    if a.check:
        text = Path(a.check).read_text(encoding="utf-8")
        if splice(text, tables) != text:
            print(f"{a.check}: the benchmark tables are out of date; run with --write")
            return 1
        print(f"{a.check}: benchmark tables up to date")
        return 0
    if a.write:
        path = Path(a.write)
        new = splice(path.read_text(encoding="utf-8"), tables)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(new, encoding="utf-8")
        os.replace(tmp, path)
        print(f"wrote the tables into {path}")
        return 0
    print(tables)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
