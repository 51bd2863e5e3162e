"""Named GPU kernel layouts (``warp_scsg.simulate.LAYOUT_PRESETS``): the study key
``simulation.layout``, its run-time override, what reaches ``simulate``, and what the
one-thread CPU path does with one. That the presets compute the same numbers is
tests/test_lanes.py's ("throughput" in its LAYOUTS)."""

from __future__ import annotations

import numpy as np
import pytest

import warp_scsg
from warp_scsg.kernels.rk4 import LANE_DEFAULTS
from warp_scsg.montecarlo import runner
from warp_scsg.montecarlo.store import StudyStore
from warp_scsg.montecarlo.study import StudyError, default_study_text, loads_study
from warp_scsg.simulate import LAYOUT_PRESETS

STUDY = """
[study]
name = "layouts"
seed = 5
instances_per_point = 2

[sweep]
traction_speed = [3.0]

[simulation]
duration = 0.01
device = "cpu"
"""


def test_presets_are_known_knobs():
    assert LAYOUT_PRESETS["default"] == {}
    assert set(LAYOUT_PRESETS) == {"default", "throughput"}
    for name, knobs in LAYOUT_PRESETS.items():
        assert set(knobs) <= set(LANE_DEFAULTS), name
        # a preset differs from the defaults, or it would be the default
        assert all(LANE_DEFAULTS[k] != v for k, v in knobs.items()), name


def test_study_key_round_trips_and_old_texts_stay():
    st = loads_study(STUDY + 'layout = "throughput"\n')
    assert st.simulation.layout == "throughput"
    again = loads_study(st.to_toml())
    assert again == st and again.simulation.layout == "throughput"
    plain = loads_study(STUDY)
    assert plain.simulation.layout == "default"
    # a study that does not set it serialises without the key, as before the key existed
    assert "layout =" not in plain.to_toml()
    assert "layout =" not in loads_study(default_study_text()).to_toml()


def test_bad_layout_is_refused_naming_the_key():
    with pytest.raises(StudyError, match=r"simulation\.layout") as e:
        loads_study(STUDY + 'layout = "fastest"\n')
    assert "throughput" in str(e.value)  # the choices are named
    with pytest.raises(StudyError, match=r"simulation\.layout"):
        loads_study(STUDY + "layout = 3\n")


def test_simulate_refuses_an_unknown_layout_before_any_work(params):
    inputs = warp_scsg.InstanceInputs.nominal(params, 1)
    with pytest.raises(ValueError, match="layout must be one of"):
        warp_scsg.simulate(params, inputs, duration=0.01, device="cpu", layout="fast")


def test_cpu_path_runs_one_thread_whatever_the_preset(params):
    """The one-thread CPU kernel has none of the lane knobs: the preset does not apply
    there (and is not recorded), and the numbers are the default's."""
    inputs = warp_scsg.InstanceInputs.nominal(params, 2)
    kw = dict(duration=0.004, window_start=0.0, device="cpu", cpu_workers=1)
    a = warp_scsg.simulate(params, inputs, layout="throughput", **kw)
    b = warp_scsg.simulate(params, inputs, **kw)
    assert a.meta["lanes"] == 1 and "layout_preset" not in a.meta
    assert not a.meta["layout"]["stats_shared"] and not a.meta["layout"]["native_publish"]
    for k in b.stats:
        np.testing.assert_array_equal(a.stats[k], b.stats[k], err_msg=k)


@pytest.fixture
def seen(monkeypatch) -> list[str]:
    """The ``layout`` of every warp_scsg.simulate call the runner makes (it runs them)."""
    calls: list[str] = []
    real = warp_scsg.simulate

    def spy(params, inputs, **kw):
        calls.append(kw["layout"])
        return real(params, inputs, **kw)

    monkeypatch.setattr(warp_scsg, "simulate", spy)
    return calls


def test_runner_passes_the_study_layout(seen, tmp_path):
    rep = runner.run_study(
        loads_study(STUDY), tmp_path / "s", cpu_workers=1, progress=False, layout="throughput"
    )
    assert rep.complete and seen and set(seen) == {"throughput"}
    # the store records the study as run, so a resume runs the same kernel
    meta = StudyStore.open(tmp_path / "s").meta
    assert loads_study(meta["study_toml"]).simulation.layout == "throughput"
    seen.clear()
    runner.run_study(loads_study(STUDY), tmp_path / "d", cpu_workers=1, progress=False)
    assert set(seen) == {"default"}
    for bad in ("quick", 1, ["throughput"]):
        with pytest.raises(StudyError, match="layout must be one of"):
            runner.run_study(loads_study(STUDY), tmp_path / "x", progress=False, layout=bad)
        with pytest.raises(StudyError, match="layout must be one of"):
            runner.resume_study(tmp_path / "s", progress=False, layout=bad)
    assert not (tmp_path / "x").exists()


def test_resume_runs_the_recorded_layout_or_the_one_asked(seen, tmp_path):
    st = loads_study(STUDY + 'layout = "throughput"\nbatch_size = 1\n')
    for out, asked, expect in (("a", None, "throughput"), ("b", "default", "default")):
        rep = runner.run_study(st, tmp_path / out, cpu_workers=1, progress=False, max_batches=1)
        assert not rep.complete
        seen.clear()
        rep = runner.resume_study(tmp_path / out, cpu_workers=1, progress=False, layout=asked)
        assert rep.complete and set(seen) == {expect}, (out, seen)
        # a resume-time choice is for that resume: the store's study text is unchanged
        meta = StudyStore.open(tmp_path / out).meta
        assert loads_study(meta["study_toml"]).simulation.layout == "throughput"


def test_preset_reaches_the_gpu_kernel_as_defaults(params, monkeypatch):
    """On a CUDA device simulate hands the preset to BatchedRK4 as its defaults, and
    layout_options as the caller's knobs (no GPU here: the device and the integrator
    are stand-ins that record what they were given)."""
    from warp_scsg.kernels import rk4

    got: list[dict] = []

    class Stop(Exception):
        pass

    def fake(spec, precision, device, **kw):
        got.append(kw)
        raise Stop

    monkeypatch.setattr(rk4, "resolve_device", lambda device: "cuda:0")
    monkeypatch.setattr(rk4, "BatchedRK4", fake)
    inputs = warp_scsg.InstanceInputs.nominal(params, 1)
    for layout, opts in (("throughput", {}), ("default", {}), ("throughput", {"lazy": False})):
        with pytest.raises(Stop):
            warp_scsg.simulate(
                params, inputs, duration=0.01, device="cuda:0", layout=layout, layout_options=opts
            )
    assert got[0]["defaults"] == LAYOUT_PRESETS["throughput"]
    assert got[1]["defaults"] == {}
    assert got[2]["defaults"] == LAYOUT_PRESETS["throughput"] and got[2]["lazy"] is False


def test_preset_knobs_are_shed_and_give_way_like_defaults(model):
    """fit_shared_memory: a preset's knobs are defaults. A card with less shared memory
    turns its stats_shared off first, then its excitation cache (as it would default
    ones), a caller's stats_gather drops stats_shared, and the caller's own knobs are
    kept."""
    from warp_scsg.kernels.rk4 import KernelLayout, fit_shared_memory
    from warp_scsg.simulate import kernel_spec

    spec = kernel_spec(model)
    preset = LAYOUT_PRESETS["throughput"]
    full, dropped = fit_shared_memory(spec, "fp32", 4, {}, None, preset)
    assert full.stats_shared and full.native_publish and dropped == ()
    assert full.cache_excitation and full.spread_excitation
    # a limit that holds the cached excitation's tiles but not the statistics tile
    cached = KernelLayout(4, cache_excitation=True, spread_excitation=True)
    limit = cached.shared_bytes(spec, "fp32")
    assert full.shared_bytes(spec, "fp32") > limit
    lay, dropped = fit_shared_memory(spec, "fp32", 4, {}, limit, preset)
    assert dropped == ("stats_shared",) and lay.native_publish and not lay.stats_shared
    assert lay.cache_excitation and lay.spread_excitation
    # one that holds only the default's tiles: the cache goes too, with its spread
    limit = KernelLayout(4).shared_bytes(spec, "fp32")
    assert cached.shared_bytes(spec, "fp32") > limit
    lay, dropped = fit_shared_memory(spec, "fp32", 4, {}, limit, preset)
    assert dropped == ("stats_shared", "cache_excitation", "spread_excitation")
    assert lay.native_publish and not (lay.stats_shared or lay.cache_excitation)
    # set by the caller, the same knob is kept and what does not fit is said
    lay, dropped = fit_shared_memory(spec, "fp32", 4, {"stats_shared": True}, limit, preset)
    assert lay.stats_shared and "stats_shared" not in dropped
    lay, _ = fit_shared_memory(spec, "fp32", 4, {"stats_gather": True}, None, preset)
    assert lay.stats_gather and not lay.stats_shared and lay.native_publish
    with pytest.raises(ValueError, match="unknown knobs"):
        fit_shared_memory(spec, "fp32", 4, {}, None, {"fast": True})


def test_cli_offers_exactly_the_presets(tmp_path, capsys):
    from warp_scsg.cli import build_parser, main

    out = str(tmp_path / "o")
    args = build_parser().parse_args(["study", "run", "--out", out, "--layout", "throughput"])
    assert args.layout == "throughput"
    assert build_parser().parse_args(["study", "run", "--out", out]).layout is None
    assert main(["study", "run", "--out", out, "--layout", "fastest"]) == 2
    err = capsys.readouterr().err
    assert "--layout" in err and all(name in err for name in LAYOUT_PRESETS)
    args = build_parser().parse_args(["study", "resume", out, "--layout", "default"])
    assert args.layout == "default"


def test_throughput_preset_on_the_cpu_is_the_default_to_rounding(params):
    """The 4-lane fp32 kernel in the default and the "throughput" layouts (run on the CPU
    as fibres), 16 varied instances over 0.12 s, past the first load-sharing flush of
    both planetary stages (0.102 s, tests/test_benchmarks_smoke.py). The shared-memory
    knobs (stats_shared, native_publish) do the same arithmetic in the same order, so
    with them alone the statistics are bit-identical. The cached excitation forms the
    stage times' excitation in another order of operations (docs/gpu.md,
    cache_excitation), so the whole preset differs by fp32 rounding carried through the
    run: here up to
    ~2e-5 of each statistic's scale (7.6e-5 of the mean torque on the torque's ripple),
    held to 1e-4 (the GPU window study's agreement
    check, benchmarks/window.py, saw up to 1e-4 of scale on the final state). On a GPU
    the compiler may contract differently; there the lanes' tolerance holds
    (tests/test_lanes.py)."""
    from benchmarks.jax_peer import varied_inputs

    inputs = varied_inputs(params, 16)
    kw = dict(duration=0.12, window_start=0.0, device="cpu", lanes=4, precision="fp32")
    a = warp_scsg.simulate(params, inputs, **kw)
    shared = {k: LAYOUT_PRESETS["throughput"][k] for k in ("stats_shared", "native_publish")}
    b = warp_scsg.simulate(params, inputs, layout_options=shared, **kw)
    c = warp_scsg.simulate(params, inputs, layout_options=LAYOUT_PRESETS["throughput"], **kw)
    assert b.meta["layout"]["stats_shared"] and b.meta["layout"]["native_publish"]
    assert c.meta["layout"]["cache_excitation"] and c.meta["layout"]["spread_excitation"]
    assert not a.meta["layout"]["stats_shared"] and not a.meta["layout"]["cache_excitation"]
    assert np.isfinite(a.stats["H_rp"]).all() and (a.stats["H_rp"] > 1.0).all()
    worst = 0.0
    for k in a.stats:
        np.testing.assert_array_equal(a.stats[k], b.stats[k], err_msg=k)
        ref = np.asarray(a.stats[k], dtype=np.float64)
        got = np.asarray(c.stats[k], dtype=np.float64)
        assert got.shape == ref.shape, k
        # spreads of T_e are ~1e-3 of T_e: compare them on the mean torque's scale, as
        # tests/test_lanes.py does
        on = "torque_em_mean" if k in ("torque_em_std", "torque_em_ripple") else k
        scale = max(float(np.abs(np.asarray(a.stats[on], dtype=np.float64)).max()), 1e-30)
        rel = float(np.abs(got - ref).max()) / scale
        assert rel <= 1e-4, f"{k}: {rel:.3g} of its scale"
        worst = max(worst, rel)
    # the cache is really in the arithmetic (else the tolerance above tests nothing)
    assert worst > 0.0
