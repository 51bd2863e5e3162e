"""Tiny CPU smoke of the benchmark code paths. Nothing here asserts a timing."""

from __future__ import annotations

import json
import platform
import sys
from importlib import metadata
from pathlib import Path

import jax
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import warp_scsg as ws  # noqa: E402
from benchmarks import cpu_peers, throughput, warp_rate  # noqa: E402
from benchmarks.bounds import occupancy  # noqa: E402
from benchmarks.environment import result_header, slug, write_result  # noqa: E402
from benchmarks.op_counts import kernel_op_counts  # noqa: E402
from benchmarks.settled import settled_steps  # noqa: E402
from benchmarks.summary import summarize  # noqa: E402
from warp_scsg.environment import PACKAGE_STACK, versions  # noqa: E402


def test_kernel_op_counts(model):
    ops = kernel_op_counts(model)
    assert ops["flops_per_rhs_fp32"] > 1000
    assert ops["rhs_ops"]["array_reads"] > 200  # the per-instance inputs
    assert ops["excitation_ops"]["sin_cos"] > 0
    assert ops["fp32_flops_per_step"] > 4 * ops["flops_per_rhs_fp32"]
    bm = ops["bytes_model"]
    assert 0 < bm["per_step_min"] < bm["per_step_max"]


def test_occupancy_from_registers():
    assert occupancy(255, 0)["threads_per_sm"] == 256
    assert occupancy(64, 0)["occupancy"] == 0.5
    assert occupancy(32, 100)["local_bytes_resident_per_sm"] == 2048 * 100


def test_warp_rate_on_cpu(params, model):
    integ, info = warp_rate.load_kernel(model, "fp32", "cpu")
    assert info["first_load_s"] >= 0
    ki, y0, _ = warp_rate._pool(model, params, 3)
    row = warp_rate.warp_rate(
        integ, ki, y0, 5, dt=params.simulation.dt, divergence=1e-3, target_s=0.01, max_steps=200
    )
    assert row["n"] == 5 and row["ok"] == 5 and row["instance_steps_per_s"] > 0
    assert warp_rate.bytes_per_instance(ki) > 141 * 4


def test_cpu_peers_smoke(params):
    r = cpu_peers.numpy_rk4(params, 2, n_steps=3)
    assert r["ok"] == 2 and r["instance_steps_per_s"] > 0
    s = cpu_peers.scipy_rk45(params, 1, span=2e-4)
    assert s["per_instance"][0]["success"] and s["actual_steps_mean"] >= 1
    w = cpu_peers.warp_cpu(params, 2, duration=4e-4, workers=1)
    assert w["ok"] == 2 and w["steps"] == 20
    assert slug("NVIDIA H100 80GB HBM3") == "nvidia-h100-80gb-hbm3"


@pytest.mark.slow  # JAX's jit of the whole model
def test_jax_peer_agrees_with_reference(params):
    from benchmarks import jax_peer

    assert jax.devices(), "JAX sees no device"

    res = jax_peer.check_agreement(params, n=2, duration=0.004, warp_device=None)
    assert res["n_steps"] == 200
    assert res["ok"], res["jax_vs_reference"]
    assert res["jax_vs_reference"]["final_state_rel"]["max"] < 1e-3


@pytest.mark.slow  # a whole benchmark CLI on the CPU
def test_throughput_cli_on_cpu(tmp_path):
    """The CPU run of the CLI writes its JSON (the README's tables from such files are
    tests/test_readme_tables.py's).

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
    assert res["model"]["window_settled"] and window == settled_steps(ws.load_params())
    assert all(r["steps"] >= window for r in res["jax_sweep"]["rows"])


@pytest.mark.slow  # a whole benchmark CLI on the CPU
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
    assert res["layout"] == "default"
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


@pytest.mark.slow  # a whole benchmark CLI on the CPU
def test_window_study_on_cpu(tmp_path):
    """benchmarks.window on the CPU device: each named layout (and one thread) timed over
    each window, its agreement with the first recorded, in the JSON."""
    from benchmarks import window

    argv = ["--device", "cpu", "--layouts", "default", "one-thread", "--sizes", "3"]
    argv += ["--steps", "20", "--check-n", "3", "--check-steps", "30", "--out", str(tmp_path)]
    window.main(argv)
    res = json.loads(next(tmp_path.glob("window_*.json")).read_text())
    first, one = res["variants"]
    assert (first["name"], first["lanes"], one["name"], one["lanes"]) == (
        "default",
        4,
        "one-thread",
        1,
    )
    rows = first["rows"]
    assert {r["statistics"] for r in rows} == {"stats_from_0", "stats_from_half", "stats_off"}
    assert [r["window_step"] for r in rows] == [0, 10, 20]
    assert all(r["ok"] == 3 and not r["settled"] for r in rows)
    assert res["settled_steps"] == settled_steps(ws.load_params())
    # the same model in another layout: status and cycles equal, the rest to rounding
    same, other = first["agreement_vs_first"], one["agreement_vs_first"]
    assert same["cycles_equal"] and all(same[k] == 0.0 for k in ("state", "acc_mesh"))
    assert other["status_equal"] and other["cycles_equal"] and other["state"] < 1e-5
    with pytest.raises(SystemExit, match="unknown layout 'fastest'"):
        window.main(["--device", "cpu", "--layouts", "fastest", "--check-n", "0"])


def test_throughput_layout_is_a_named_layout():
    args = throughput._parser().parse_args(["--layout", "throughput"])
    assert args.layout == "throughput"
    assert throughput._parser().parse_args([]).layout == "default"
    with pytest.raises(SystemExit):
        throughput._parser().parse_args(["--layout", "ga+np"])


def test_settled_window_covers_the_slowest_mesh(params, model):
    """Every timed window covers three periods of the slowest mesh at the rated speed,
    and warp_rate keeps to at least ``min_steps`` however short its target time."""
    from warp_scsg.kinematics import kinematics

    steps = settled_steps(params)
    f = kinematics(params, params.motor.rated_speed_rpm).mesh_frequencies
    assert min(f) == f[3]  # the second planetary stage
    period_steps = 1.0 / f[3] / params.simulation.dt
    assert 3 * period_steps <= steps < 3 * period_steps + 1
    integ, _ = warp_rate.load_kernel(model, "fp32", "cpu")
    ki, y0, _ = warp_rate._pool(model, params, 3)
    row = warp_rate.warp_rate(
        integ, ki, y0, 2, dt=params.simulation.dt, divergence=1e-3, target_s=1e-6, min_steps=321
    )
    assert row["steps"] == 321 and row["ok"] == 2
    assert row["simulated_s"] == 321 * params.simulation.dt


@pytest.mark.slow  # 256 instances over the settled window
def test_settled_window_flushes_stage_4_in_every_instance(params, model):
    """In settled_steps steps every pool instance (1427-1491 rpm) has ended a stage-4
    mesh cycle after the one that started its count, so its load sharing was flushed;
    in two periods of the rated speed (the first definition) many had not."""
    integ, _ = warp_rate.load_kernel(model, "fp32", "cpu")
    ki, y0, _ = warp_rate._pool(model, params, 256)
    dt = params.simulation.dt

    def stage4_flushes(steps):
        run = integ.run(ki, y0, dt=dt, n_steps=steps, window_step=0, divergence=1e-3)
        assert (run.status == 0).all()
        return run.acc_cycle[5]

    assert (stage4_flushes(settled_steps(params)) >= 1).all()
    assert (stage4_flushes(settled_steps(params, cycles=2)) == 0).any()


def test_cold_study_estimate_adds_the_compile():
    """The cold-cache study estimate is the warm study plus the cold compile, less the
    warm kernel load only where the first load was a cache hit (a first load that had
    compiled is no warm load: subtracting it would take off the very compile the
    estimate adds, and leave it near the warm study)."""
    base = {
        "e2e_study": {"wall_s": 20.0, "returncode": 0},
        "cold_compile": {"compile_s": 28.0},
    }
    hit = {**base, "warp_compile": {"first_load_s": 0.5, "first_load_was_cached": True}}
    miss = {**base, "warp_compile": {"first_load_s": 29.9, "first_load_was_cached": False}}
    assert summarize(hit)["e2e_wall_s_cold_cache_estimate"] == 47.5
    assert summarize(miss)["e2e_wall_s_cold_cache_estimate"] == 48.0
    assert summarize(miss)["target_e2e_met_cold_cache"] is True


def test_versions_keep_the_keys_and_order_asked():
    """One version helper: distributions, "python", renamed keys, absent ones said so."""
    v = versions(("python", ("warp", "warp-lang"), "numpy", "no-such-distribution-x"))
    assert list(v) == ["python", "warp", "numpy", "no-such-distribution-x"]
    assert v["python"] == platform.python_version()
    assert v["warp"] == metadata.version("warp-lang") and v["numpy"] == np.__version__
    assert v["no-such-distribution-x"] == "not installed"
    assert list(versions()) == list(PACKAGE_STACK)  # the Monte Carlo store's
    with pytest.raises(ValueError, match="a name is a string or a"):
        versions([("warp",)])


def test_result_header_and_its_file_name(tmp_path):
    """A result's first fields in their order, the card only with a device, and the file
    named from the result's own date."""
    assert list(result_header("x")) == ["what", "date", "cpu", "cores"]
    head = result_header("x", device="cpu")
    assert list(head) == ["what", "date", "cpu", "cores", "card"] and head["card"] is None
    res = {**head, "date": "2027-01-02T03:04:05.6+00:00", "rows": [1, 2]}
    p = write_result(res, tmp_path, "bench", "AMD EPYC 7B13 64-Core Processor")
    assert p.name == "bench_amd-epyc-7b13-64-core-processor_2027-01-02T0304.json"
    back = json.loads(p.read_text())
    assert back == res and list(back) == list(res)
    assert write_result(res, tmp_path, "sass_static").name == "sass_static_2027-01-02T0304.json"


def test_study_trace_on_cpu(tmp_path):
    """benchmarks.study_trace runs a study through the command line with the runner's
    pieces timed per thread, writes them with the result header, and puts every wrapped
    name back."""
    import json

    from benchmarks import study_trace
    from warp_scsg.montecarlo import runner

    study = tmp_path / "tiny.toml"
    study.write_text(
        'schema_version = 1\n[study]\nname = "trace"\nseed = 3\ninstances_per_point = 2\n'
        "[sweep]\ntraction_speed = [3.0]\n[simulation]\nduration = 0.02\n"
    )
    before = runner.run_study
    rc = study_trace.main(
        [str(tmp_path), "--label", "t", "--", "study", "run", str(study), "--out",
         str(tmp_path / "s"), "--workers", "1", "--no-progress", "--no-summary"]
    )  # fmt: skip
    assert rc == 0 and runner.run_study is before
    (f,) = tmp_path.glob("study_trace_*.json")
    res = json.loads(f.read_text())
    assert res["label"] == "t" and res["not_wrapped"] == []
    pieces = {e[1] for e in res["events"]}
    assert {"run_study", "prepare", "simulate_batch", "StudyStore.put_batch"} <= pieces
    for _thread, _piece, start, end in res["events"]:
        assert 0 <= start <= end <= res["end_s"]
