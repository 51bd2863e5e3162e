"""The Warp kernel on the CPU device against the fp64 NumPy reference."""

import numpy as np
import pytest

import warp_scsg as ws
from warp_scsg.simulate import StepTooLargeError, stability_limit
from warp_scsg.testing import varied_inputs


def _inputs(params, n, seed=3):
    return varied_inputs(params, n, seed)


KW = dict(duration=0.06, dt=1e-5, window_start=0.02)


@pytest.fixture(scope="module")
def runs(params):
    inp = _inputs(params, 3)
    ref = ws.simulate(params, inp, device="numpy", **KW)
    f32 = ws.simulate(params, inp, device="cpu", precision="fp32", **KW)
    f64 = ws.simulate(params, inp, device="cpu", precision="fp64", **KW)
    return inp, ref, f32, f64


def test_fp32_agrees_with_fp64_reference(runs):
    """Issue tolerances: LSC 0.005 absolute, RMS current 0.2 %, mesh peak force 0.5 %."""
    _, ref, f32, _ = runs
    a, b = f32.stats, ref.stats
    assert np.all(a["status"] == 0) and np.all(b["status"] == 0)
    for k in ("H_sp", "H_rp", "H_sp_mean", "H_rp_mean"):
        assert np.max(np.abs(a[k] - b[k])) < 0.005, k
    assert np.max(np.abs(a["stator_current_rms"] / b["stator_current_rms"] - 1)) < 2e-3
    assert np.max(np.abs(a["mesh_force_max"] / b["mesh_force_max"] - 1)) < 5e-3
    assert np.array_equal(a["n_cycles"], b["n_cycles"])
    assert np.all(b["n_cycles"][:, 0] >= 5)


def test_fp64_kernel_matches_reference_closely(runs):
    _, ref, _, f64 = runs
    for k in (
        "H_sp",
        "H_rp",
        "stator_current_rms",
        "mesh_force_max",
        "torque_em_mean",
        "rotor_speed_mean",
        "drum_torque_mean",
        "mesh_force_rms",
    ):
        np.testing.assert_allclose(f64.stats[k], ref.stats[k], rtol=1e-9, atol=1e-9, err_msg=k)
    np.testing.assert_allclose(f64.final_state, ref.final_state, rtol=1e-8, atol=1e-12)


def test_bitwise_deterministic(params, runs):
    inp, _, f32, _ = runs
    again = ws.simulate(params, inp, device="cpu", precision="fp32", **KW)
    for k, v in f32.stats.items():
        assert np.array_equal(v, again.stats[k]), k
    assert np.array_equal(f32.final_state, again.final_state)


def test_a_start_prepared_ahead_gives_the_same_run(params, runs):
    """simulate(prepared=prepare_start(...)) runs what simulate would have prepared,
    bit for bit; a start prepared for other inputs is refused."""
    from warp_scsg.simulate import prepare_start

    inp, _, f32, _ = runs
    ahead = ws.simulate(
        params, inp, device="cpu", precision="fp32", prepared=prepare_start(params, inp), **KW
    )
    for k, v in f32.stats.items():
        assert np.array_equal(v, ahead.stats[k]), k
    assert np.array_equal(f32.final_state, ahead.final_state)
    other = _inputs(params, 3, seed=4)
    with pytest.raises(ValueError, match="prepared: made by prepare_start for other"):
        ws.simulate(params, inp, device="cpu", prepared=prepare_start(params, other), **KW)


def test_every_output_written(params):
    """Histories start as NaN (poisoned); after a run every record is written."""
    inp = _inputs(params, 2)
    r = ws.simulate(
        params,
        inp,
        device="cpu",
        duration=0.01,
        dt=1e-5,
        window_start=0.002,
        history=ws.HistoryRequest(instances=(1,), every=7),
    )
    for k, v in r.histories.items():
        assert np.all(np.isfinite(v)), k
    assert r.histories["mesh_force"].shape == (1, len(r.history_time), 22)
    for k, v in r.stats.items():
        assert np.all(np.isfinite(v)), k


def test_blow_up_is_flagged_and_contained(params, runs):
    inp, _, f32, _ = runs
    d = inp.to_dict()
    # instance 1 gets a huge STE swing: its mesh deflection passes the divergence bound
    d["ste_harmonic_amplitude"][1] = 9e-4
    bad = ws.simulate(params, ws.InstanceInputs.from_dict(d), device="cpu", **KW)
    assert bad.stats["status"][1] == 2
    assert 0 <= bad.stats["fail_step"][1] < KW["duration"] / KW["dt"]
    for k, v in f32.stats.items():
        assert np.array_equal(v[[0, 2]], bad.stats[k][[0, 2]]), k


def test_step_above_stability_bound_refused(params):
    lim = stability_limit(params)
    assert 1e-5 < lim < 1e-3
    with pytest.raises(StepTooLargeError, match="stability bound"):
        ws.simulate(params, ws.InstanceInputs.nominal(params), duration=0.01, dt=1.05 * lim)


def test_rk4_order_is_four(params):
    """Final-state error against a fine step; the fitted slope must be near 4."""
    inp = _inputs(params, 1, seed=5)
    T = 2e-3
    fine = ws.simulate(
        params, inp, device="cpu", precision="fp64", duration=T, dt=T / 2560, window_start=0.0
    )
    dts = [T / 40, T / 80, T / 160, T / 320]
    errs = []
    for dt in dts:
        r = ws.simulate(
            params, inp, device="cpu", precision="fp64", duration=T, dt=dt, window_start=0.0
        )
        errs.append(np.linalg.norm((r.final_state - fine.final_state)[0, :136]))
    print("RK4 errors", errs)
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 3.6 < slope < 4.4, (slope, errs)


def test_kernel_against_solve_ivp(params, model):
    """Independent check: SciPy's adaptive DOP853 at rtol 1e-10 on the fp64 right-hand side."""
    from warp_scsg.excitation import prepare
    from warp_scsg.reference import solve_ivp_reference

    inp = _inputs(params, 1, seed=7)
    T = 4e-3
    ivp = solve_ivp_reference(model, prepare(model, inp), T)
    # RK4's own error at the default step: 2.4e-6 of the deflections with the shipped 14
    # TVMS harmonics (5e-7 with 3; their top one is 5 steps a period), 1.7e-7 at half
    # the step (fourth order)
    for precision, dt, tol in (("fp64", 2e-5, 5e-6), ("fp64", 1e-5, 5e-7), ("fp32", 2e-5, 2e-3)):
        r = ws.simulate(
            params, inp, device="cpu", precision=precision, duration=T, dt=dt, window_start=0.0
        )
        # compare the mechanical deflections and currents, relative to their own scale
        for sl in (slice(0, 68), slice(137, 141)):
            err = np.max(np.abs(r.final_state[0, sl] - ivp[0, sl])) / np.max(np.abs(ivp[0, sl]))
            assert err < tol, (precision, sl, err)


def test_cpu_sharding_matches_one_process(params, runs):
    inp, _, f32, _ = runs
    sharded = ws.simulate(params, inp, device="cpu", precision="fp32", cpu_workers=2, **KW)
    assert sharded.meta["cpu_workers"] == 2
    for k, v in f32.stats.items():
        assert np.array_equal(v, sharded.stats[k]), k


def test_memory_estimate_refuses_what_cannot_fit(params, model, monkeypatch):
    from warp_scsg.excitation import prepare
    from warp_scsg.kernels import rk4
    from warp_scsg.simulate import kernel_inputs, kernel_spec

    prep = prepare(model, _inputs(params, 2))
    integ = rk4.BatchedRK4(kernel_spec(model), "fp32", "cpu")
    monkeypatch.setattr(rk4, "device_free_bytes", lambda dev: 1000)
    with pytest.raises(MemoryError, match="batches of at most"):
        integ.run(
            kernel_inputs(prep),
            prep.y0.T.copy(),
            dt=2e-5,
            n_steps=10,
            window_step=0,
            divergence=1e-3,
        )
    assert rk4.estimate_bytes(1000, 316, "fp32") > 1000 * 4 * 141


def test_prepare_kernel_imports_the_module_a_cuda_load_takes(params):
    """simulate.prepare_kernel generates and imports, with no device, the very module
    that the 4-lane load of that layout then takes from the cache of modules."""
    from warp_scsg.kernels import rk4
    from warp_scsg.kernels.variants import named_variant
    from warp_scsg.simulate import get_model, kernel_spec, prepare_kernel

    spec = kernel_spec(get_model(params))
    prepare_kernel(params, precision="fp32", layout="default")
    key = (spec.digest(), "fp32", named_variant(rk4.LANES, "default"))
    assert key in rk4._MODULES
    assert rk4._load_module(spec, "fp32", key[2]) is rk4._MODULES[key]
    held = dict(rk4._MODULES)
    prepare_kernel(params, layout="default", device="cpu")  # a CPU device loads nothing
    assert rk4._MODULES == held
    with pytest.raises(ValueError, match="layout"):
        prepare_kernel(params, layout="fastest")


def test_the_wave_estimate_of_an_h100_is_two_blocks_an_sm(params, monkeypatch):
    """The wave estimated without a kernel: on an sm_90 card of 132 SMs (227 KB of
    shared memory a block) a 4-lane kernel at 255 registers holds two blocks of 32
    instances an SM, whichever layout (registers bound both), so 8448; None on the CPU
    and for one thread per instance."""
    from types import SimpleNamespace

    from warp_scsg.kernels import rk4
    from warp_scsg.simulate import get_model, instances_per_wave, kernel_spec

    spec = kernel_spec(get_model(params))
    assert rk4.estimated_instances_per_wave(spec, "fp32", "cpu") is None
    assert instances_per_wave(params, device="cpu", estimate=True) is None
    card = SimpleNamespace(sm_count=132, max_shared_memory_per_block=232_448)
    monkeypatch.setattr(rk4, "_wp", lambda: SimpleNamespace(get_device=lambda d: card))
    for layout in ("default", "throughput"):
        assert rk4.estimated_instances_per_wave(spec, "fp32", "cuda:0", layout) == 8448
    assert rk4.estimated_instances_per_wave(spec, "fp32", "cuda:0", "default", lanes=1) is None
    # a card whose blocks cannot hold the tiles runs one thread per instance: no estimate
    small = SimpleNamespace(sm_count=132, max_shared_memory_per_block=48 * 1024)
    monkeypatch.setattr(rk4, "_wp", lambda: SimpleNamespace(get_device=lambda d: small))
    assert rk4.estimated_instances_per_wave(spec, "fp32", "cuda:0", "default") is None
