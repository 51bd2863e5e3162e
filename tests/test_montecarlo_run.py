"""Running studies on the Warp CPU device: reproducibility, replay, failures, CLI.

Tiny studies (a few instances, 0.02-0.05 s simulated) keep this fast on a
2-core machine; every run uses one CPU worker process.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json

import numpy as np
import pytest
from conftest import CONTRACT_STATS_KEYS, history_toml, tolerances_toml

import warp_scsg
from warp_scsg.montecarlo import runner, statistics
from warp_scsg.montecarlo.cli import main as cli_main
from warp_scsg.montecarlo.store import StoreError, open_histories, open_reference, open_results
from warp_scsg.montecarlo.study import StudyError, loads_study


def tiny(
    n: int = 3,
    speeds=(2.0, 4.0),
    duration: float = 0.02,
    batch: int = 2,
    method: str = "lhs",
    seed: int | None = 7,
    history: bool = True,
) -> str:
    seed_line = f"seed = {seed}\n" if seed is not None else ""
    hist = history_toml(100) if history else ""
    return f"""
[study]
name = "tiny"
{seed_line}instances_per_point = {n}
[sampling]
method = "{method}"
[sweep]
traction_speed = {list(speeds)}
[simulation]
duration = {duration}
device = "cpu"
batch_size = {batch}
{hist}
{tolerances_toml(grades="r4 = 7")}[vary.mesh_stiffness_scale]
distribution = "truncnormal"
mean = 1.0
sd = 0.05
low = 0.85
high = 1.15
[statistics.limits]
H_rp = 1.05
stator_current_rms = 40.0
"""


def run(text: str, out, **kw):
    kw.setdefault("cpu_workers", 1)
    kw.setdefault("progress", False)
    return runner.run_study(loads_study(text), out, **kw)


def assert_same_results(a, b):
    assert list(a["instance"].values) == list(b["instance"].values)
    assert set(a.data_vars) == set(b.data_vars)
    for v in a.data_vars:
        x, y = np.asarray(a[v].values), np.asarray(b[v].values)
        assert x.dtype == y.dtype, v
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), v


@pytest.fixture(scope="module")
def base_store(tmp_path_factory):
    out = tmp_path_factory.mktemp("base") / "store"
    rep = run(tiny(), out)
    assert rep.complete and rep.n_done == 6
    return out


def test_store_follows_the_contract(base_store):
    ds = open_results(base_store)
    assert set(CONTRACT_STATS_KEYS) <= set(ds.data_vars)
    for f in warp_scsg.InstanceInputs.field_names():
        assert f"in_{f}" in ds.data_vars
    assert ds["in_ste_harmonic_amplitude"].dims == ("instance", "mesh", "harmonic")
    assert ds["h_rp_planet"].dims == ("instance", "stage", "planet")
    assert ds["in_runout_amplitude"].dims == ("instance", "member")
    assert ds["sweep_point"].dims == ("instance",)
    assert list(ds["traction_speed"].values) == [2.0, 2.0, 2.0, 4.0, 4.0, 4.0]
    assert "coal_hardness" in ds.coords
    for key in ("study_toml", "params_toml", "seed_entropy", "package_version", "warp_version"):
        assert ds.attrs[key]
    assert ds.attrs["device"] == "cpu" and ds.attrs["seed_entropy"] == "7"
    assert ds.attrs["complete"] == 1
    # common random numbers: sample j is the same gearbox at both speeds
    a = ds["in_runout_amplitude"].values
    assert np.array_equal(a[0], a[3]) and not np.array_equal(a[0], a[1])


def test_same_seed_same_results_whatever_the_batching(base_store, tmp_path):
    rep = run(tiny(batch=1), tmp_path / "again")
    assert rep.batches_computed == 6
    assert_same_results(open_results(base_store), open_results(tmp_path / "again"))


def test_other_seed_other_results(base_store, tmp_path):
    run(tiny(seed=8), tmp_path / "other")
    a = open_results(base_store)["in_runout_amplitude"].values
    b = open_results(tmp_path / "other")["in_runout_amplitude"].values
    assert not np.array_equal(a, b)


def test_fresh_entropy_is_recorded_and_replayable(tmp_path):
    rep = run(tiny(seed=None, n=2, speeds=(3.0,), history=False), tmp_path / "fresh")
    ds = open_results(rep.store)
    ent = int(ds.attrs["seed_entropy"])
    assert ent > 2**64  # a 128-bit SeedSequence entropy
    r = runner.replay_instance(rep.store, 1)
    assert r.identical()


def test_replay_one_instance_alone(base_store):
    r = runner.replay_instance(base_store, 4)
    assert r.device == "cpu" and r.precision == "fp32"
    assert r.identical(), r.max_relative_difference()


def test_replay_in_fp64_on_the_numpy_reference(base_store):
    r = runner.replay_instance(base_store, 2, device="numpy")
    assert r.precision == "fp64"
    d = r.max_relative_difference(["stator_current_rms", "drum_torque_mean", "mesh_force_max"])
    assert d["stator_current_rms"] < 2e-3, d  # RMS current within 0.2 %
    assert d["mesh_force_max"] < 5e-3, d  # per-mesh peak force within 0.5 %
    for key in ("H_sp", "H_rp"):
        assert np.max(np.abs(r.stats[key] - r.stored[key])) < 5e-3  # LSC within 0.005


def test_histories_and_reference_runs(base_store):
    h = open_histories(base_store)
    assert list(h["hist_instance"].values) == [0, 3]  # sample 0 at both speeds
    assert {"i_a", "i_b", "i_c", "mesh_force", "torque_drum"} <= set(h.data_vars)
    assert h["mesh_force"].dims == ("hist_instance", "time", "mesh")
    ref = open_reference(base_store)
    assert list(ref["case"].values) == ["error_free", "paper_nominal"]
    assert ref["H_rp"].dims == ("case", "sweep_point", "stage")
    assert np.all(ref["in_ste_mean"].sel(case="error_free").values == 0.0)
    assert np.all(ref["in_ste_mean"].sel(case="paper_nominal").values > 0.0)


def test_run_refuses_an_existing_store(base_store, tmp_path):
    with pytest.raises(StoreError, match="already holds a study store"):
        run(tiny(), base_store)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    with pytest.raises(StoreError, match="not empty"):
        run(tiny(), tmp_path / "full")


def test_run_refuses_a_missing_store_package_before_any_store(monkeypatch, tmp_path):
    """The store's packages are looked for, not imported, before a store is created; a
    missing one is a StoreError naming it, and no store is left."""
    import sys

    monkeypatch.setitem(sys.modules, "zarr", None)  # what a missing package finds
    with pytest.raises(StoreError, match="needs the 'zarr' package"):
        run(tiny(), tmp_path / "s")
    assert not (tmp_path / "s" / "store.json").exists()
    # a package held in sys.modules without a spec (a stub) counts as there
    import types

    monkeypatch.setitem(sys.modules, "zarr", types.ModuleType("zarr"))
    runner._require_store_packages()


def _patched(monkeypatch, hook):
    real = warp_scsg.simulate

    def fake(params, inputs, **kw):
        hook(inputs, kw)
        return real(params, inputs, **kw)

    monkeypatch.setattr(warp_scsg, "simulate", fake)


def test_failed_batch_is_retried_at_half_size(monkeypatch, base_store, tmp_path):
    calls = []

    def hook(inputs, kw):
        calls.append(inputs.n)
        # the first batch of 3 runs with the 4 reference runs in one launch
        if inputs.n == 7:
            raise RuntimeError("simulated device error")

    _patched(monkeypatch, hook)
    rep = run(tiny(batch=3, history=False), tmp_path / "retry")
    assert rep.complete
    assert any("retrying as two halves" in m for m in rep.log)
    # failed first launch, the reference alone, the batch's halves, the second batch
    assert calls == [7, 4, 1, 2, 3]
    a = open_results(base_store)
    b = open_results(tmp_path / "retry")
    for v in ("H_rp", "stator_current_rms", "in_ste_mean"):
        assert np.array_equal(a[v].values, b[v].values)


def test_batch_failing_twice_stops_and_keeps_finished(monkeypatch, base_store, tmp_path):
    def hook(inputs, kw):
        # batches of 2 are [0,2) [2,4) [4,6); the reference run has 4 instances. Fail every
        # batch of at most 2 that holds a 4 m/min instance: [2,4) fails, its half [2,3) runs,
        # its half [3,4) fails again and the study stops with 3 instances kept.
        if inputs.n <= 2 and np.any(inputs.field("traction_speed") == 4.0):
            raise RuntimeError("out of memory")

    _patched(monkeypatch, hook)
    out = tmp_path / "stop"
    with pytest.raises(runner.StudyFailed) as ei:
        run(tiny(batch=2, history=False), out)
    msg = str(ei.value)
    assert "failed again at half size" in msg and "scsg study resume" in msg and "\n" not in msg
    kept = open_results(out)
    assert kept.attrs["complete"] == 0
    assert list(kept["instance"].values) == [0, 1, 2]
    assert "3 of 6 instances are kept" in msg
    monkeypatch.undo()
    rep = runner.resume_study(out, cpu_workers=1, progress=False)
    assert rep.complete
    full = open_results(out)
    ref = open_results(base_store)
    for v in ("H_sp", "H_rp", "stator_current_rms", "mesh_force_max", "in_ste_mean"):
        assert np.array_equal(full[v].values, ref[v].values), v


def test_configuration_errors_are_not_retried(monkeypatch, tmp_path):
    def hook(inputs, kw):
        raise warp_scsg.StepTooLargeError("dt too large")

    _patched(monkeypatch, hook)
    with pytest.raises(StudyError, match="simulation: dt too large"):
        run(tiny(history=False), tmp_path / "cfg")


def test_failed_instances_counted_and_kept_out(monkeypatch, tmp_path):
    real = warp_scsg.simulate

    def fake(params, inputs, **kw):
        res = real(params, inputs, **kw)
        if inputs.n > 1:  # instance 1 of each batch diverges
            res.stats["status"][1] = 2
            res.stats["fail_step"][1] = 123
            res.stats["H_rp"][1] = 1e9
            res.stats["stator_current_rms"][1] = np.nan
        return res

    monkeypatch.setattr(warp_scsg, "simulate", fake)
    rep = run(tiny(n=4, batch=2, history=False), tmp_path / "bad")
    assert rep.n_failed == 4
    s = statistics.summarize(rep.store)
    assert s["excluded"]["total"] == 4
    assert s["excluded"]["by_status"] == {"2 diverged": 4}
    assert {e["fail_step"] for e in s["excluded"]["instances"]} == {123}
    ds = open_results(rep.store)
    for pt in s["points"]:
        assert pt["n_excluded"] == 2 and pt["n_ok"] == 2
        d = pt["H_rp"]["stage3"]
        sel = (ds["sweep_point"].values == pt["sweep_point"]) & (ds["status"].values == 0)
        assert d["n"] == 2
        assert d["mean"] == pytest.approx(ds["H_rp"].values[sel, 0].mean())
        assert d["max"] < 1e8
    text = statistics.format_summary(s)
    assert "excluded from statistics: 4 instances (4 diverged)" in text


def test_cli_run_summary_and_json(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(tiny(history=False))
    out = tmp_path / "cli_store"
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = cli_main(
            ["study", "run", str(p), "--out", str(out), "--workers", "1", "--no-progress"]
        )
    assert rc == 0, se.getvalue()
    assert _device_lines(se.getvalue()) == [_cpu_line(1)]  # once, on stderr
    assert "6 of 6 instances done" in so.getvalue()
    assert "H_rp stage3" in so.getvalue() and "stator_current_rms [A], limit 40" in so.getvalue()
    so = io.StringIO()
    with contextlib.redirect_stdout(so):
        assert cli_main(["study", "summary", str(out), "--json"]) == 0
    s = json.loads(so.getvalue())
    pt = s["points"][0]
    assert set(pt["H_rp"]["stage4"]) >= {"mean", "std", "p5", "p50", "p95", "p_exceed", "limit"}
    assert pt["H_rp"]["stage4"]["limit"] == 1.05
    assert len(pt["dynamic_factor"]) == 22
    assert s["sensitivity"]["method"] == "spearman"
    # resume of a complete store computes nothing
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        assert cli_main(["study", "resume", str(out), "--no-progress", "--no-summary"]) == 0
    assert "(0 computed now" in so.getvalue()
    assert _device_lines(se.getvalue()) == [_cpu_line(None)]
    assert not _device_lines(so.getvalue())
    se = io.StringIO()
    with contextlib.redirect_stderr(se):
        assert cli_main(["study", "summary", str(tmp_path / "nope")]) == 1
    assert se.getvalue().count("\n") == 1 and "no such store" in se.getvalue()


def _device_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith(("running on", "no CUDA device"))]


def _cpu_line(workers: int | None) -> str:
    """What the device line says on this host for the Warp CPU path."""
    return runner.device_line("cpu", workers)


def test_cpu_line_on_this_host():
    # the test suite runs on the CPU; on a host without CUDA (CI) the line says so
    cores = runner.usable_cores()
    line = runner.device_line("cpu")
    no_cuda = runner.resolve_device("auto") == "cpu"
    assert line == ("no CUDA device: " if no_cuda else "") + (
        f"running on {cores} CPU core" + ("s" if cores != 1 else "")
    )


def test_run_options_as_object_or_keywords(tmp_path):
    opts = runner.RunOptions(device="numpy", cpu_workers=1, progress=False)
    # keyword arguments replace the fields of the object; the object stays as it was
    both = runner.RunOptions.of(opts, {"max_batches": 2, "device": "cpu"}, "run_study")
    assert (both.device, both.max_batches, both.cpu_workers) == ("cpu", 2, 1)
    assert (opts.device, opts.max_batches) == ("numpy", None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.device = "cpu"  # type: ignore[misc]
    # a misspelt setting is refused by name before anything runs
    with pytest.raises(
        TypeError, match="run_study\\(\\) got an unexpected keyword argument 'devcie'"
    ):
        runner.run_study("no-such-study.toml", tmp_path / "s", devcie="cpu")
    with pytest.raises(TypeError, match="resume_study\\(\\): options must be a RunOptions"):
        runner.resume_study(tmp_path / "s", {"device": "cpu"})
    assert not (tmp_path / "s").exists()


def test_device_line(monkeypatch):
    monkeypatch.setattr(runner, "usable_cores", lambda: 2)
    monkeypatch.setattr(runner, "resolve_device", lambda d: "cpu")  # no CUDA device
    assert runner.device_line("cpu") == "no CUDA device: running on 2 CPU cores"
    assert runner.device_line("cpu", 2) == "no CUDA device: running on 2 CPU cores"
    assert runner.device_line("cpu", 1) == "no CUDA device: running on 1 of 2 CPU cores"
    assert runner.device_line("cpu", 3) == "no CUDA device: running on 3 CPU processes on 2 cores"
    assert runner.device_line("numpy") == "running on the NumPy reference (fp64, 1 CPU core)"
    monkeypatch.setattr(runner, "usable_cores", lambda: 1)
    assert runner.device_line("cpu") == "no CUDA device: running on 1 CPU core"
    monkeypatch.setattr(runner, "resolve_device", lambda d: "cuda:0")  # a card, not used
    assert runner.device_line("cpu") == "running on 1 CPU core"
    monkeypatch.setattr(runner, "device_name", lambda d: "NVIDIA H100 80GB HBM3")
    assert runner.device_line("cuda:0") == "running on cuda:0 (NVIDIA H100 80GB HBM3)"
    monkeypatch.setattr(runner, "device_name", lambda d: None)
    assert runner.device_line("cuda:1") == "running on cuda:1"


def test_saltelli_gives_sobol_indices(tmp_path):
    text = tiny(n=2, speeds=(3.0,), method="saltelli", batch=0, history=False)
    rep = run(text, tmp_path / "sobol")
    ds = open_results(rep.store)
    groups = json.loads(ds.attrs["groups"])
    assert rep.n_instances == 2 * (len(groups) + 2)
    s = statistics.summarize(rep.store)
    assert s["sensitivity"]["method"] == "sobol"
    entry = s["sensitivity"]["points"][0]
    res = entry["outputs"]["stator_current_rms"]["groups"]
    assert {e["group"] for e in res} == set(groups)
    assert all({"S1", "ST", "S1_conf", "ST_conf"} <= set(e) for e in res)
    # 2 base samples resolve nothing: every interval reaches zero, and the flags say so
    for e in res:
        assert e["ST_resolved"] == (e["ST"] - e["ST_conf"] > 0)
        assert e["S1_resolved"] == (e["S1"] - e["S1_conf"] > 0)
    from warp_scsg.montecarlo.report import write_report

    page = write_report(rep.store, tmp_path / "r").read_text(encoding="utf-8")
    unresolved = sum(not e["ST_resolved"] for e in res[:5])
    assert unresolved > 0
    assert page.count("not resolved: its 95 % interval reaches 0") >= unresolved


def _same_store(a, b) -> None:
    """Every array of the results, the reference runs and the histories equal, and the
    same batches (ranges, failed counts)."""
    assert_same_results(open_results(a), open_results(b))
    for read in (open_reference, open_histories):
        x, y = read(a), read(b)
        assert (x is None) == (y is None)
        if x is not None:
            for v in x.variables:
                assert np.array_equal(x[v].values, y[v].values, equal_nan=x[v].dtype.kind == "f"), v

    def ranges(p):
        m = json.loads((p / "manifest.json").read_text())["batches"]
        return sorted((e["start"], e["stop"], e["n_failed"]) for e in m.values())

    assert ranges(a) == ranges(b)


def test_inputs_drawn_ahead_give_the_store_drawn_in_place(monkeypatch, tmp_path):
    # batches of 2: while a launch runs, the next one's inputs are drawn on the helper
    # thread, with their start (simulate's prepared=); without it each launch draws its
    # own. Same arrays, same batches.
    import importlib

    ws_sim = importlib.import_module("warp_scsg.simulate")  # the module, not the function

    made = []
    orig = ws_sim.prepare_start
    monkeypatch.setattr(ws_sim, "prepare_start", lambda *a, **k: made.append(1) or orig(*a, **k))
    ahead = run(tiny(), tmp_path / "ahead")
    assert ahead.profile.seconds.get("inputs_ahead", 0.0) > 0.0  # the pipeline ran
    assert made  # and the launches it fed used the start prepared there
    monkeypatch.setattr(ws_sim, "prepare_start", orig)
    from warp_scsg.montecarlo.batches import Batches

    monkeypatch.setattr(Batches, "prefetch", lambda self, ranges: None)
    alone = run(tiny(), tmp_path / "alone")
    assert "inputs_ahead" not in alone.profile.seconds
    _same_store(tmp_path / "ahead", tmp_path / "alone")


SEQ_TINY = """
[study]
name = "sequential-tiny"
seed = 3
instances_per_point = 2
[sampling]
method = "random"
[sweep]
traction_speed = [2.0, 4.0]
[simulation]
duration = 0.02
device = "cpu"
[tolerances]
grade = 6
runout = true
[tolerances.pin_error]
tangential_um = [15.0, 20.0]
radial_um = [15.0, 20.0]
[statistics]
target_exceedance = 0.3
confidence = 0.9
max_instances_per_point = 4
[statistics.limits]
K_gamma = 1.12
"""


def test_sequential_decisions_on_held_statistics_equal_the_stores(tmp_path):
    # straight through, every look is decided on the statistics the run holds; one launch
    # a call, every look is decided on what a resume reads from the store
    held = run(SEQ_TINY, tmp_path / "held")
    assert held.finished and held.n_done == 8  # two looks: 2 cells x 2, then x 4
    part = tmp_path / "read"
    rep = run(SEQ_TINY, part, max_batches=1)
    calls = 1
    while not rep.complete:
        rep = runner.resume_study(part, cpu_workers=1, progress=False, max_batches=1)
        calls += 1
    assert calls >= 2
    _same_store(tmp_path / "held", part)


def test_instances_prepared_on_threads_equal_one_call(monkeypatch):
    # two blocks of PREPARE_BLOCK on two threads give the arrays of one call bit for bit
    # (the operating points, pin errors and so the equilibrium's active sets differ)
    import importlib

    from warp_scsg.excitation import prepare

    sim = importlib.import_module("warp_scsg.simulate")  # the module, not the function

    params = warp_scsg.load_params()
    n = sim.PREPARE_BLOCK + 100
    rng = np.random.default_rng(4)
    inputs = warp_scsg.InstanceInputs.nominal(params, n).replace(
        traction_speed=rng.uniform(1.0, 5.0, n),
        pin_error_tangential=rng.normal(0.0, 20e-6, (n, 2, 4)),
    )
    model = sim.get_model(params)
    monkeypatch.setattr(importlib.import_module("warp_scsg.devices"), "usable_cores", lambda: 2)
    threaded = sim.prepare_instances(model, inputs, "equilibrium")
    whole = prepare(model, inputs, "equilibrium")
    assert threaded.n == whole.n == n
    for f in dataclasses.fields(whole):
        if f.name != "n":
            a, b = getattr(whole, f.name), getattr(threaded, f.name)
            assert a.shape == b.shape and a.dtype == b.dtype, f.name
            assert a.tobytes() == b.tobytes(), f.name


def test_store_files_read_back_as_xarrays_writer_would_write(base_store, tmp_path):
    """Every file of a real store (batches, histories, reference) rewritten by xarray's
    own Zarr writer reads back identical to the store's (montecarlo/store_files.py)."""
    import xarray as xr

    from warp_scsg.montecarlo.store_files import _xarray_to_zarr, open_zarr

    files = sorted(base_store.rglob("*.zarr.zip"))
    kinds = {f.name for f in files} | {f.parent.parent.name for f in files}
    assert {"data.zarr.zip", "history.zarr.zip", "reference"} <= kinds
    for k, f in enumerate(files):
        ds = open_zarr(f)
        for v in ds.variables.values():
            v.encoding = {}
        _xarray_to_zarr(ds, tmp_path / f"{k}.zarr.zip")
        xr.testing.assert_identical(open_zarr(tmp_path / f"{k}.zarr.zip"), ds)
