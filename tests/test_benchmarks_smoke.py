"""Tiny CPU smoke of the benchmark code paths (issue 7). Nothing here asserts a timing."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import warp_scsg as ws  # noqa: E402
from benchmarks import cpu_peers, readme_table, throughput  # noqa: E402


def test_kernel_op_counts(model):
    ops = throughput.kernel_op_counts(model)
    assert ops["flops_per_rhs_fp32"] > 1000
    assert ops["rhs_ops"]["array_reads"] > 200  # the per-instance inputs
    assert ops["excitation_ops"]["sin_cos"] > 0
    assert ops["fp32_flops_per_step"] > 4 * ops["flops_per_rhs_fp32"]
    bm = ops["bytes_model"]
    assert 0 < bm["per_step_min"] < bm["per_step_max"]


def test_occupancy_from_registers():
    assert throughput.occupancy(255, 0)["threads_per_sm"] == 256
    assert throughput.occupancy(64, 0)["occupancy"] == 0.5
    assert throughput.occupancy(32, 100)["local_bytes_resident_per_sm"] == 2048 * 100


def test_warp_rate_on_cpu(params, model):
    integ, info = throughput.load_kernel(model, "fp32", "cpu")
    assert info["first_load_s"] >= 0
    ki, y0, _ = throughput._pool(model, params, 3)
    row = throughput.warp_rate(
        integ, ki, y0, 5, dt=params.simulation.dt, divergence=1e-3, target_s=0.01, max_steps=200
    )
    assert row["n"] == 5 and row["ok"] == 5 and row["instance_steps_per_s"] > 0
    assert throughput.bytes_per_instance(ki) > 141 * 4


def test_cpu_peers_smoke(params):
    r = cpu_peers.numpy_rk4(params, 2, n_steps=3)
    assert r["ok"] == 2 and r["instance_steps_per_s"] > 0
    s = cpu_peers.scipy_rk45(params, 1, span=2e-4)
    assert s["per_instance"][0]["success"] and s["actual_steps_mean"] >= 1
    w = cpu_peers.warp_cpu(params, 2, duration=4e-4, workers=1)
    assert w["ok"] == 2 and w["steps"] == 20
    assert cpu_peers.slug("NVIDIA H100 80GB HBM3") == "nvidia-h100-80gb-hbm3"


def test_jax_peer_agrees_with_reference(params):
    from benchmarks import jax_peer

    assert jax.devices(), "JAX sees no device"

    res = jax_peer.check_agreement(params, n=2, duration=0.004, warp_device=None)
    assert res["n_steps"] == 200
    assert res["ok"], res["jax_vs_reference"]
    assert res["jax_vs_reference"]["final_state_rel"]["max"] < 1e-3


def test_throughput_cli_cpu_and_table(tmp_path):
    """The CPU run of the CLI writes its JSON; the README table renders from it.

    JAX is a dev dependency: its peer runs here (no --no-jax), and must succeed."""
    argv = [
        "--cpu",
        "--out",
        str(tmp_path),
        "--cpu-warp-sizes",
        "2",
        "--cpu-warp-duration",
        "4e-4",
        "--cpu-numpy-sizes",
        "2",
        "--cpu-numpy-steps",
        "3",
        "--cpu-repeats",
        "1",
        "--scipy-n",
        "1",
        "--scipy-span",
        "2e-4",
        "--jax-sizes",
        "2",
        "--agree-duration",
        "0.002",
        "--target-seconds",
        "0.01",
    ]
    throughput.main(argv)
    files = list(tmp_path.glob("throughput_*.json"))
    assert len(files) == 1
    res = json.loads(files[0].read_text())
    assert res["kind"] == "cpu"
    peers = {r["peer"] for r in res["cpu_peers"]["rows"]}
    assert peers == {"warp_cpu", "numpy_rk4_fp64", "scipy_solve_ivp_rk45"}
    assert res["jax_agreement"].get("ok") is True, res["jax_agreement"]
    assert "error" not in res["jax_sweep"], res["jax_sweep"]
    assert res["jax_sweep"]["rows"][0]["instance_steps_per_s"] > 0, res["jax_sweep"]
    # JAX is timed over the settled window too
    window = res["model"]["window_steps"]
    assert res["model"]["window_settled"] and window == throughput.settled_steps(ws.load_params())
    assert all(r["steps"] >= window for r in res["jax_sweep"]["rows"])
    text = readme_table.render(None, (files[0], res))
    assert "| path | device |" in text and "NumPy RK4" in text


def test_gpu_sections_survive_on_cpu(tmp_path):
    """The --gpu sections on the CPU device: each one runs or records its error."""
    throughput.main(
        [
            "--gpu",
            "--device",
            "cpu",
            "--out",
            str(tmp_path),
            "--sizes",
            "2",
            "--target-seconds",
            "0.01",
            "--no-jax",
            "--no-cold",
            "--no-ncu",
            "--e2e-instances",
            "5",
            "--e2e-duration",
            "0.002",
        ]
    )
    res = json.loads(next(tmp_path.glob("throughput_*.json")).read_text())
    assert "error" in res["kernel_properties"]  # a CUDA-only query, recorded, not raised
    # --no-jax: no JAX section is run or recorded
    assert "jax_sweep" not in res and "jax_agreement" not in res
    assert res["warp_gpu_sweep"]["rows"][0]["ok"] == 2
    # every timed window of the run is at least the settled one
    window = res["model"]["window_steps"]
    assert res["model"]["window_settled"] and window >= 5000
    assert all(r["steps"] >= window for r in res["warp_gpu_sweep"]["rows"])
    ev = res["bound_evidence"]
    assert all(ev[k]["steps"] >= window for k in ("baseline", "statistics_off", "inputs_shared"))
    assert res["ceilings"]["fp32_fma_flops_per_s"] > 0
    assert res["e2e_study"]["returncode"] == 0, res["e2e_study"]
    assert res["e2e_study"]["n_instances"] == 5
    assert np.isfinite(res["summary"]["warp_best"]["instance_steps_per_s"])
    gpu = (next(tmp_path.glob("throughput_*.json")), res)
    assert "Warp kernel" in readme_table.render(gpu, None)


def test_layouts_on_cpu(tmp_path, monkeypatch):
    """benchmarks.layouts on the CPU device: the agreement check of a second layout
    against the first, and the statistics-off timing, recorded in its JSON."""
    from benchmarks import layouts

    argv = ["layouts", "--device", "cpu", "--variants", "4", "4::ga", "--sizes", "40"]
    argv += ["--stats-off-sizes", "40", "--check-n", "6", "--check-steps", "30"]
    argv += ["--target-seconds", "0.01", "--out", str(tmp_path)]
    monkeypatch.setattr(sys, "argv", argv)
    layouts.main()
    res = json.loads(next(tmp_path.glob("layouts_*.json")).read_text())
    first, gather = res["variants"]
    assert first["stats_gather"] is False and gather["stats_gather"] is True
    # the same arithmetic with the memory accesses reordered (0.0 seen on the CPU)
    agree = gather["agreement_vs_first"]
    assert agree["status_equal"] and agree["cycles_equal"]
    assert max(agree[k] for k in ("acc_mesh", "acc_scalar", "acc_lsc", "state")) < 1e-6
    off = gather["rates_stats_off"][0]
    assert res["window_settled"] and res["window_steps"] >= 5000
    assert all(r["steps"] >= res["window_steps"] for v in res["variants"] for r in v["rates"])
    assert off["steps"] >= res["window_steps"]
    assert off["stats"] is False and off["ok"] == 40
    # the winner as --layout flags for benchmarks.throughput: one of the two timed
    best = layouts.best_flags(next(tmp_path.glob("layouts_*.json")), 40)
    faster = max(res["variants"], key=lambda v: v["rates"][0]["instance_steps_per_s"])
    assert best == ("ga" if faster["stats_gather"] else "")
    from warp_scsg.kernels.rk4 import LANE_DEFAULTS

    both = {**LANE_DEFAULTS, "lanes": 4, "stats_gather": True, "native_publish": True}
    assert layouts.flags_of(both) == "ga+np"
    assert throughput.layout_flags(layouts.flags_of(both)) == {
        "stats_gather": True,
        "native_publish": True,
    }


def test_best_flags_skips_what_layout_flags_cannot_express(tmp_path):
    from benchmarks import layouts
    from warp_scsg.kernels.rk4 import LANE_DEFAULTS

    def row(rate, **knobs):
        v = {**LANE_DEFAULTS, "lanes": 4, "max_registers": None, "shared_own": True, **knobs}
        v["agreement_vs_first"] = {"status_equal": True, "cycles_equal": True, "state": 1e-5}
        v["rates"] = [{"n": 10, "instance_steps_per_s": rate}]
        return v

    drift = row(8.0, stats_gather=True, native_publish=True)
    drift["agreement_vs_first"]["acc_lsc"] = 2e-3  # beyond the agreement rule
    no_cycles = row(7.0, native_publish=True)
    no_cycles["agreement_vs_first"].pop("cycles_equal")  # a file before the check

    res = {
        "variants": [
            row(1.0),
            row(3.0, shared_own=False, native_publish=True),  # fastest, not expressible
            row(2.0, stats_gather=True),
            row(9.0, max_registers=168),  # capped: left out
            drift,
            no_cycles,
        ]
    }
    path = tmp_path / "layouts_x.json"
    path.write_text(json.dumps(res))
    assert layouts.best_flags(path, 10) == "ga"


def test_window_pick_layout(tmp_path, capsys, monkeypatch):
    """The device call's pick: fastest agreeing variant without an @ edit, its fc twin
    within 3 %, the first variant's layout unless it beats it by more than 2 %."""
    from benchmarks import window

    same = {"acc_mesh": 1e-5, "state": 8e-5, "status_equal": True, "cycles_equal": True}

    def v(text, rate, agree=same, n=10):
        rows = [
            {"n": n, "steps": 5090, "statistics": "stats_from_0", "instance_steps_per_s": rate},
            # a short window, or one without the statistics, must not decide
            {"n": n, "steps": 174, "statistics": "stats_from_0", "instance_steps_per_s": 99.0},
            {"n": n, "steps": 5090, "statistics": "stats_off", "instance_steps_per_s": 99.0},
        ]
        return {"variant": text, "rows": rows, "agreement_vs_first": agree}

    def pick(*variants, **kw):
        return window.pick_layout({"variants": list(variants)}, **kw)

    base = v("4", 1.0)
    assert pick(base, v("4::xc+xs", 1.3), v("4::stats+np+xc+xs", 1.5)) == "stats+np+xc+xs"
    # its fast-compile twin within 3 % wins; 4 % slower it does not
    assert pick(base, v("4::xc+xs", 1.5), v("4::xc+xs+fc", 1.46)) == "xc+xs+fc"
    assert pick(base, v("4::xc+xs", 1.5), v("4::xc+xs+fc", 1.44)) == "xc+xs"
    assert pick(base, v("4::xc+xs", 1.01), v("4::fc", 1.0)) == ""  # within the 2 % margin
    assert pick(v("4", 1.0), v("4::fc", 0.99)) == ""  # the baseline's twin: no gain
    # an @ edit, a disagreeing variant and one at another N are never picked
    bad = {**same, "cycles_equal": False}
    drift = {**same, "acc_lsc": 2e-3}
    assert pick(base, v("4@noflush", 9.0), v("4::np", 9.0, bad), v("4::ga", 9.0, drift)) == ""
    assert pick(base, v("4::np", 1.2), v("4::ga", 9.0, n=5), n=10) == "np"
    # a study that starts from a preset keeps it unless beaten by the margin
    preset = v("4::stats+np+xc+xs", 1.0)
    assert pick(preset, v("4::stats+np+xc+xs+ss", 1.01), v("4", 0.7)) == "stats+np+xc+xs"
    assert pick(preset, v("4::stats+np+xc+xs+ss", 1.05)) == "stats+np+xc+xs+ss"
    assert pick(v("4::stats+np@assignrot", 1.0), v("4::np", 1.01)) == "stats+np"
    for res, what in [
        ({"variants": [{"variant": "4", "rows": []}]}, "no rows"),
        ({"variants": [{k: x for k, x in base.items() if k != "agreement_vs_first"}]}, "check"),
        ({"variants": [v("4", 1.0, n=5), v("4::np", 2.0)]}, "baseline"),
    ]:
        with pytest.raises(ValueError, match=what):
            window.pick_layout(res)
    # the command line reads the latest window JSON of a folder
    (tmp_path / "window_gpu_2026-01-01T0000.json").write_text(json.dumps({"variants": [base]}))
    (tmp_path / "window_gpu_2026-01-02T0000.json").write_text(
        json.dumps({"variants": [base, v("4::xc+xs", 2.0)]})
    )
    monkeypatch.setattr(sys, "argv", ["window", "--pick", str(tmp_path)])
    window.main()
    assert capsys.readouterr().out.strip() == "xc+xs"


def test_settled_window_covers_the_slowest_mesh(params, model):
    """Every timed window covers three periods of the slowest mesh at the rated speed,
    and warp_rate keeps to at least ``min_steps`` however short its target time."""
    from warp_scsg.kinematics import kinematics

    steps = throughput.settled_steps(params)
    f = kinematics(params, params.motor.rated_speed_rpm).mesh_frequencies
    assert min(f) == f[3]  # the second planetary stage
    period_steps = 1.0 / f[3] / params.simulation.dt
    assert 3 * period_steps <= steps < 3 * period_steps + 1
    integ, _ = throughput.load_kernel(model, "fp32", "cpu")
    ki, y0, _ = throughput._pool(model, params, 3)
    row = throughput.warp_rate(
        integ, ki, y0, 2, dt=params.simulation.dt, divergence=1e-3, target_s=1e-6, min_steps=321
    )
    assert row["steps"] == 321 and row["ok"] == 2
    assert row["simulated_s"] == 321 * params.simulation.dt


def test_window_edit_removes_the_cycle_flushes(params, model, tmp_path, monkeypatch):
    """benchmarks.window: the 'noflush' diagnosis edit leaves the per-cycle load sharing
    without a cycle end, only in the integrator it builds, and the run is recorded."""
    from benchmarks import window
    from warp_scsg.kernels import rk4
    from warp_scsg.simulate import kernel_spec

    spec = kernel_spec(model)
    ki, y0, _ = throughput._pool(model, params, 3)
    kin, yy = throughput._tile(ki, y0, 3)
    dt = params.simulation.dt

    def flushes(integ):  # mesh cycles ended (rows 4, 5) after 700 steps
        run = integ.run(kin, yy, dt=dt, n_steps=700, window_step=0, divergence=1e-3)
        return run.acc_cycle[4:6]

    plain, v, _ = window.edited_integrator("4", spec, "cpu")
    edited, v2, label = window.edited_integrator("4@noflush", spec, "cpu")
    assert v == v2 and "@noflush (2 lines)" in label
    assert (flushes(plain)[0] >= 1).all()  # stage 3 (172 Hz) ends a cycle by 700 steps
    assert (flushes(edited) == 0).all()
    # stats_shared layouts update the statistics in functions without the step counter
    shared, _, label = window.edited_integrator("4::stats@noflush", spec, "cpu")
    assert "@noflush" in label and (flushes(shared) == 0).all()
    # the edited module was registered only while its integrator was built
    again = rk4.BatchedRK4(spec, "fp32", "cpu", **v)
    assert again.module is plain.module and again.module is not edited.module
    argv = ["window", "--device", "cpu", "--variants", "4", "4@noflush", "--sizes", "3"]
    argv += ["--check-n", "3", "--check-steps", "700"]
    monkeypatch.setattr(sys, "argv", [*argv, "--steps", "20", "--out", str(tmp_path)])
    window.main()
    res = json.loads(next(tmp_path.glob("window_*.json")).read_text())
    rows = res["variants"][1]["rows"]
    assert {r["statistics"] for r in rows} == {"stats_from_0", "stats_from_half", "stats_off"}
    assert [r["window_step"] for r in rows] == [0, 10, 20]
    assert all(r["ok"] == 3 for r in rows) and "noflush" in res["edits"]
    # each variant's agreement run against the first: the plain layout with itself
    # exactly, the edit without its cycle ends (the forces and state untouched)
    same, edit = (v["agreement_vs_first"] for v in res["variants"])
    assert same["cycles_equal"] and all(same[k] == 0.0 for k in ("state", "acc_mesh"))
    assert not edit["cycles_equal"] and edit["state"] == 0.0
    assert all(v["load_and_warmup_s"] > 0 for v in res["variants"])


def _apply_edit(model, edit: str, text: str, marker: str, plain_text: str | None = None):
    """Layout ``text``'s fp32 source with benchmarks.window's ``edit`` applied: the
    number of lines it replaced, the edited source, the edited line holding ``marker``
    and the line holding it in layout ``plain_text`` (None where there is none, or no
    ``plain_text``)."""
    import re

    from benchmarks import window
    from benchmarks.layouts import _resolved, _variant
    from warp_scsg.kernels import rk4
    from warp_scsg.simulate import kernel_spec

    spec = kernel_spec(model)
    pattern, repl, _ = window.EDITS[edit]

    def source(t):
        return rk4.KernelLayout(**_resolved(_variant(t))).source(spec, "fp32")

    edited, count = re.subn(pattern, repl, source(text), flags=re.M)
    line = next((x for x in edited.splitlines() if marker in x), None)
    plain = None
    if plain_text is not None:
        plain = next((x for x in source(plain_text).splitlines() if marker in x), None)
    return count, edited, line, plain


def test_window_assignexc_edit_is_the_plain_layouts_line(model):
    """benchmarks.window's 'assignexc' edit turns exactly the per-step excitation
    publish of a native_publish layout back into the tile_assign of the plain layouts
    (word for word), and matches nothing where there is no native publish."""
    from benchmarks import window
    from warp_scsg.simulate import kernel_spec

    marker = "excitation_base(lane, t, rpm0)"
    count, _, line, plain = _apply_edit(model, "assignexc", "4::stats+np", marker, "4::stats")
    assert count == 1
    assert line == plain and "wp.tile_assign(TB" in line
    assert _apply_edit(model, "assignexc", "4", marker)[0] == 0
    with pytest.raises(SystemExit, match="matched nothing"):
        window.edited_module("4@assignexc", kernel_spec(model))


def test_window_assignrot_edit_is_the_plain_layouts_line(model):
    """The 'assignrot' edit turns exactly the once-per-launch rotation publish of a
    native_publish layout (with or without the cached excitation) back into the
    tile_assign of the plain layouts, word for word."""
    marker = "rotation(lane, rpm0, dt)"
    for native, plain_text in (("4::stats+np+xc+xs", "4::stats+xc+xs"), ("4::stats+np", "4")):
        count, edited, line, plain = _apply_edit(model, "assignrot", native, marker, plain_text)
        assert count == 1, native
        assert line == plain and "wp.tile_assign(TR" in line
        assert "publish_B(TR" not in edited
    assert _apply_edit(model, "assignrot", "4::xc+xs", marker)[0] == 0


def test_copy_for_carry_keeps_binaries_and_metadata_only(tmp_path):
    """benchmarks.precompile.copy_for_carry copies each cache entry's binary and .meta,
    leaves out the generated .cu and Warp's half-built _p<pid>_t<tid> folders."""
    from benchmarks.precompile import copy_for_carry

    cache = tmp_path / "cache" / "1.19.0"
    done = cache / "wp_mod_fp32_abc"
    done.mkdir(parents=True)
    (done / "wp_mod_fp32_abc.cu").write_text("x" * 1000)
    (done / "wp_mod_fp32_abc.meta").write_text("{}")
    (done / "wp_mod_fp32_abc.sm90.cubin").write_bytes(b"\0" * 10)
    half = cache / "wp_mod_fp32_abc_p123_t456"
    half.mkdir()
    (half / "wp_mod_fp32_abc.meta").write_text("{}")
    empty = cache / "wp_mod_fp32_def"
    empty.mkdir()
    (empty / "wp_mod_fp32_def.cu").write_text("y")
    n = copy_for_carry(tmp_path / "cache", tmp_path / "carry")
    got = sorted(
        str(p.relative_to(tmp_path / "carry"))
        for p in (tmp_path / "carry").rglob("*")
        if p.is_file()
    )
    assert got == [
        "1.19.0/wp_mod_fp32_abc/wp_mod_fp32_abc.meta",
        "1.19.0/wp_mod_fp32_abc/wp_mod_fp32_abc.sm90.cubin",
    ]
    assert n == 12


def test_settled_window_flushes_stage_4_in_every_instance(params, model):
    """In settled_steps steps every pool instance (1427-1491 rpm) has ended a stage-4
    mesh cycle after the one that started its count, so its load sharing was flushed;
    in two periods of the rated speed (the first definition) many had not."""
    integ, _ = throughput.load_kernel(model, "fp32", "cpu")
    ki, y0, _ = throughput._pool(model, params, 256)
    dt = params.simulation.dt

    def stage4_flushes(steps):
        run = integ.run(ki, y0, dt=dt, n_steps=steps, window_step=0, divergence=1e-3)
        assert (run.status == 0).all()
        return run.acc_cycle[5]

    assert (stage4_flushes(throughput.settled_steps(params)) >= 1).all()
    assert (stage4_flushes(throughput.settled_steps(params, cycles=2)) == 0).any()


def test_cold_study_estimate_adds_the_compile():
    """The cold-cache study estimate is the warm study plus the cold compile, less the
    warm kernel load only where the first load was a cache hit. (Before this was
    fixed, a first load that had compiled was subtracted as if it were a warm load, and
    the H200 run T1015 reported ~20 s cold for a 20 s warm study and a 28 s compile.)"""
    base = {
        "e2e_study": {"wall_s": 20.0, "returncode": 0},
        "cold_compile": {"compile_s": 28.0},
    }
    hit = {**base, "warp_compile": {"first_load_s": 0.5, "first_load_was_cached": True}}
    miss = {**base, "warp_compile": {"first_load_s": 29.9, "first_load_was_cached": False}}
    assert throughput.summarize(hit)["e2e_wall_s_cold_cache_estimate"] == 47.5
    assert throughput.summarize(miss)["e2e_wall_s_cold_cache_estimate"] == 48.0
    assert throughput.summarize(miss)["target_e2e_met_cold_cache"] is True
