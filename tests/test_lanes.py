"""The lane-split kernel (the GPU default) against the one-thread kernel, on the CPU.

On the CPU the lanes of a block run as Warp's cooperative fibers, so the exchanges
through shared memory and the barriers are exercised as on the GPU.
"""

import numpy as np
import pytest

import warp_scsg as ws
from benchmarks.jax_peer import varied_inputs
from warp_scsg.kernels.codegen import sincos_turns_lines
from warp_scsg.kernels.codegen_lanes import generate_lane_source, partition
from warp_scsg.kernels.rk4 import LANE_DEFAULTS, KernelLayout, fit_shared_memory
from warp_scsg.simulate import LAYOUT_PRESETS, get_model, kernel_spec

# 37 instances: one full block of 32 and a padded one
N = 37
KW = dict(duration=0.008, dt=1e-5, window_start=0.002)
HIST = ws.HistoryRequest(instances=(0, 33), every=13)


@pytest.fixture(scope="module")
def inputs(params):
    d = varied_inputs(params, N, seed=11).to_dict()
    # instance 5 gets a huge STE swing and diverges part-way (as in test_kernel)
    d["ste_harmonic_amplitude"][5] = 9e-4
    return ws.InstanceInputs.from_dict(d)


#: the lane layout before LANE_DEFAULTS (kept selectable; benchmarks compare with it)
PLAIN = {
    "balance": "contiguous",
    "rotate": False,
    "acc_shared": False,
    "lazy": False,
    "stats_shared": False,
    "stats_gather": False,
    "native_publish": False,
}


def _run(params, inputs, precision, lanes, layout_options=None):
    return ws.simulate(
        params,
        inputs,
        device="cpu",
        precision=precision,
        lanes=lanes,
        history=HIST,
        layout_options=layout_options,
        **KW,
    )


@pytest.fixture(scope="module")
def fp64_one(params, inputs):
    return _run(params, inputs, "fp64", 1)


#: the layouts the tests run: the default, the plain one, the default with the
#: statistics gathered into locals, the exchange tiles written natively and the meshes
#: spread over the lanes (even_elements), with the
#: statistics in shared memory, and with the step-start state and the statistics in
#: shared memory written natively (every tile a native publish writes)
LAYOUTS = {
    "default": None,
    "plain": PLAIN,
    "gather": {"stats_gather": True, "native_publish": True, "balance": "even_elements"},
    "stats": {"stats_shared": True},
    "yshared": {"y_shared": True, "stats_shared": True, "native_publish": True},
    # warp_scsg.simulate.LAYOUT_PRESETS: what `simulation.layout = "throughput"` runs
    "throughput": LAYOUT_PRESETS["throughput"],
    # the excitation formed twice a step and cached (its own cells written natively)
    "cached": {"cache_excitation": True},
    # ... and spread over the lanes: a lane forms other lanes' meshes, across a barrier;
    # with the scattered partition the writers are both below and above their readers
    # (Warp's CPU fibers resume in thread order after a barrier, so with "even", where
    # every write goes to a higher lane, a missing barrier would hardly show)
    "spread": {
        "cache_excitation": True,
        "spread_excitation": True,
        "stats_shared": True,
        "spread_stats": True,
        "balance": "lpt",
    },
    # the same with each lane keeping its own meshes' statistics (session 7's form)
    "spread_owned": {
        "cache_excitation": True,
        "spread_excitation": True,
        "stats_shared": True,
        "balance": "lpt",
    },
    # the statistics kept by lanes that do not own the meshes, in global memory and
    # gathered into locals (the shared form is in "spread")
    "spread_stats": {"spread_stats": True, "stats_gather": True},
}


@pytest.fixture(scope="module", params=list(LAYOUTS))
def fp64_pair(request, params, inputs, fp64_one):
    """(one thread, 4 lanes, options) in fp64; 4 lanes in the default layout
    (LANE_DEFAULTS: the excitation rotated, accumulator in shared memory, even
    partition, lazy reads), in the plain one (none of those) and with stats_shared."""
    opts = LAYOUTS[request.param]
    return fp64_one, _run(params, inputs, "fp64", 4, opts), opts


@pytest.mark.parametrize("balance", ["contiguous", "even", "even_elements", "lpt"])
def test_partition_covers_everything_once(model, balance):
    spec = kernel_spec(model)
    for lanes in (2, 4, 8):
        p = partition(spec, lanes, balance)
        rows = sorted(r for rr in p.rows for r in rr)
        assert rows == list(range(spec.n_state)), lanes
        els = sorted(e for ee in p.elements for e in ee)
        assert els == list(range(len(spec.el_dofs))), lanes
        # the motor (speed deviation, 4 currents) lives with the rotor
        assert set(range(spec.n_state - 5, spec.n_state)) <= set(p.rows[p.lane_e])
        assert p.dof_lane[spec.ro_u] == p.lane_e
        if balance != "even_elements":
            # every element goes with the lane of its highest DOF (a mesh: its planet)
            for e, dofs in enumerate(spec.el_dofs):
                assert p.local_element(e)[0] == p.dof_lane[max(dofs)]
        else:
            # the DOFs split as "even"; only meshes move, from the busiest lanes
            even = partition(spec, lanes, "even")
            assert p.dof_lane == even.dof_lane and p.rows == even.rows
            for e, dofs in enumerate(spec.el_dofs):
                if spec.el_mesh[e] < 0:
                    assert p.local_element(e)[0] == p.dof_lane[max(dofs)]
            meshes = [sum(spec.el_mesh[e] >= 0 for e in els) for els in p.elements]
            before = [sum(spec.el_mesh[e] >= 0 for e in els) for els in even.elements]
            assert sum(meshes) == sum(before) and max(meshes) <= max(before)
            if lanes == 4:
                assert max(meshes) < max(before), (meshes, before)
        if balance in ("even", "even_elements"):
            # contiguous, and no lane over ceil(n_state / lanes) + 1 entries
            assert list(p.dof_lane) == sorted(p.dof_lane)
            assert p.n_entries <= -(-spec.n_state // lanes) + 1, (lanes, p.n_entries)
    with pytest.raises(ValueError, match="lanes"):
        partition(spec, 0)
    with pytest.raises(ValueError, match="precision"):
        generate_lane_source(spec, "fp16", 4)
    with pytest.raises(ValueError, match="balance"):
        partition(spec, 4, "random")


@pytest.mark.parametrize("lanes", [2, 4, 8])
def test_cached_excitation_jobs_cover_every_mesh_once(model, lanes):
    """Owned or spread, every mesh's excitation and the drum torque are formed by exactly
    one lane, and spread, no lane forms more than its share."""
    from warp_scsg.kernels.codegen_lanes import _excite_jobs

    spec = kernel_spec(model)
    part = partition(spec, lanes, "even")
    n = len(spec.mesh_stage)
    for spread in (False, True):
        jobs = _excite_jobs(spec, part, spread)
        assert sorted(m for meshes, _ in jobs for m in meshes) == list(range(n))
        assert sum(drum for _, drum in jobs) == 1
    counts = [len(meshes) for meshes, _ in _excite_jobs(spec, part, True)]
    assert max(counts) <= -(-n // lanes) and min(counts) >= n // lanes


@pytest.mark.parametrize("lanes", [2, 4, 8])
def test_spread_statistics_cover_everything_once(model, lanes):
    """Owned or spread, every mesh's statistics and each planetary stage's load sharing
    are kept by exactly one lane; spread, the busiest lane keeps less than it owns."""
    from warp_scsg.kernels import codegen_lanes as cl

    spec = kernel_spec(model)
    part = partition(spec, lanes, "even")
    n = len(spec.mesh_stage)

    def work(jobs):
        return [
            len(meshes) * cl._STAT_COST_MESH
            + len(stages) * cl._STAT_COST_LSC
            + (cl._STAT_COST_SCALAR if ln == part.lane_e else 0.0)
            for ln, (meshes, stages) in enumerate(jobs)
        ]

    for spread in (False, True):
        jobs = cl._stat_jobs(spec, part, spread)
        assert sorted(m for meshes, _ in jobs for m in meshes) == list(range(n))
        assert sorted(s for _, stages in jobs for s in stages) == [0, 1]
        rows = cl._stat_rows(spec, part, spread)
        assert sum(len(r) for r in rows) == 3 * n + 2 * 20
    owned, spread = work(cl._stat_jobs(spec, part)), work(cl._stat_jobs(spec, part, True))
    assert max(spread) < max(owned), (spread, owned)
    # greedy: no lane more than the largest piece of work above the idlest
    assert max(spread) - min(spread) <= max(
        cl._STAT_COST_MESH, cl._STAT_COST_LSC, cl._STAT_COST_SCALAR
    )
    named = KernelLayout(lanes, spread_stats=True).module_name(spec, "fp32")
    plain = KernelLayout(lanes, spread_stats=False).module_name(spec, "fp32")
    assert named == plain.replace("_fp32_", "ss_fp32_")


@pytest.mark.parametrize("spread_stats", [False, True])
def test_shared_statistics_read_forces_from_the_tile(model, spread_stats):
    """With the lane's own vectors in registers (shared_own=False), the statistics of
    stats_shared still read every force from the force tile: their function has no
    force vector to read from."""
    import re

    spec = kernel_spec(model)
    lay = KernelLayout(4, shared_own=False, stats_shared=True, spread_stats=spread_stats)
    src = lay.source(spec, "fp32")
    bodies = re.findall(r"^def stats_\d\(.*?(?=^@wp\.func|^@wp\.kernel)", src, flags=re.M | re.S)
    assert len(bodies) == 4 and all("T2[" in b for b in bodies[1:])
    assert not any("fvec" in b for b in bodies)


def test_layout_defaults_and_refusals():
    lay = KernelLayout(4)
    for k, v in LANE_DEFAULTS.items():
        assert getattr(lay, k) == v, k
    assert KernelLayout(4, rotate=False).rotate is False
    one = KernelLayout(1)
    assert (one.rotate, one.acc_shared, one.balance) == (False, False, "contiguous")
    for bad in ({"rotate": True}, {"acc_shared": True}, {"balance": "even"}):
        with pytest.raises(ValueError, match="option of the lane layout"):
            KernelLayout(1, **bad)
    with pytest.raises(ValueError, match="balance must be one of"):
        KernelLayout(4, balance="evn")
    # the gather is of the global accumulators, which stats_shared replaces
    assert KernelLayout(4, stats_shared=True).stats_gather is False
    with pytest.raises(ValueError, match="exclude each other"):
        KernelLayout(4, stats_shared=True, stats_gather=True)
    # the cache is formed by rotating the step's angles: no cache without rotate
    assert KernelLayout(4, rotate=False).cache_excitation is False
    assert KernelLayout(4, cache_excitation=True).rotate is True
    with pytest.raises(ValueError, match="cache_excitation needs rotate"):
        KernelLayout(4, rotate=False, cache_excitation=True)
    assert KernelLayout(4).spread_excitation is False
    # a knob asked for brings what it needs, unless the caller turned that off
    lay = KernelLayout(4, spread_excitation=True)
    assert lay.cache_excitation and lay.rotate
    with pytest.raises(ValueError, match="spread_excitation needs cache_excitation"):
        KernelLayout(4, spread_excitation=True, cache_excitation=False)
    with pytest.raises(ValueError, match="needs rotate"):
        spec = kernel_spec(get_model(ws.load_params()))
        generate_lane_source(spec, "fp32", 4, cache_excitation=True)


def test_fast_compile_changes_only_the_build_options(model):
    """``fast_compile`` is a compiler setting, not a change of the kernel: the same
    source but for the module options, which gain Warp's optimization level 2 (NVRTC
    --Ofast-compile=min), and a module name of its own (its own kernel-cache entry)."""
    spec = kernel_spec(model)
    base, fast = KernelLayout(4), KernelLayout(4, fast_compile=True)
    assert base.fast_compile is False
    a, b = (lay.source(spec, "fp32").splitlines() for lay in (base, fast))
    differ = [(x, y) for x, y in zip(a, b, strict=True) if x != y]
    assert len(differ) == 1
    old, new = differ[0]
    assert old.startswith("wp.set_module_options(") and "optimization_level" not in old
    assert new == old.replace("}", ', "optimization_level": 2}')
    assert fast.module_name(spec, "fp32") != base.module_name(spec, "fp32")
    with pytest.raises(ValueError, match="fast_compile=True is an option of the lane layout"):
        KernelLayout(1, fast_compile=True)


def test_unknown_layout_option_is_refused(params):
    inp = ws.InstanceInputs.nominal(params, 2)
    with pytest.raises(ValueError, match=r"unknown layout_options \['rotation'\]"):
        ws.simulate(
            params, inp, device="cpu", lanes=4, layout_options={"rotation": True}, duration=0.001
        )


def test_layout_shed_to_fit_shared_memory(model):
    """A device with less shared memory a block than the default layout's tiles gets the
    default-on knobs turned off in order; knobs the caller set are kept, and a layout
    that cannot fit is refused with the bytes it needs."""
    spec = kernel_spec(model)
    free = dict.fromkeys(("balance", "rotate", "acc_shared", "y_shared", "lazy", "stats_shared"))
    full = KernelLayout(4).shared_bytes(spec, "fp64")
    assert fit_shared_memory(spec, "fp64", 4, dict(free), None) == (KernelLayout(4), ())
    assert fit_shared_memory(spec, "fp64", 4, dict(free), full) == (KernelLayout(4), ())
    lay, dropped = fit_shared_memory(spec, "fp64", 4, dict(free), full - 1)
    assert dropped == ("acc_shared",) and lay.rotate and not lay.acc_shared
    assert lay.shared_bytes(spec, "fp64") <= full - 1
    bare = KernelLayout(4, acc_shared=False, rotate=False).shared_bytes(spec, "fp64")
    lay, dropped = fit_shared_memory(spec, "fp64", 4, dict(free), bare)
    assert dropped == ("acc_shared", "rotate") and lay.shared_bytes(spec, "fp64") == bare
    # stats_shared asked for explicitly stays; the default-on knobs make room for it
    lay, dropped = fit_shared_memory(spec, "fp64", 4, {**free, "stats_shared": True}, full)
    assert lay.stats_shared and dropped == ("acc_shared", "rotate")
    with pytest.raises(ValueError, match=r"needs \d+ B of shared memory a block"):
        fit_shared_memory(spec, "fp64", 4, {**free, "stats_shared": True}, bare)
    with pytest.raises(ValueError, match="allows 1000 B"):
        fit_shared_memory(spec, "fp32", 4, dict(free), 1000)
    # one thread per instance has no tiles
    assert fit_shared_memory(spec, "fp64", 1, {}, 1000) == (KernelLayout(1), ())
    # a cache from a preset is shed first (after stats_shared), and rotate, which it
    # needs, is not shed while a cache the caller asked for stays
    cached = KernelLayout(4, cache_excitation=True).shared_bytes(spec, "fp64")
    assert cached > full
    preset = {"cache_excitation": True}
    lay, dropped = fit_shared_memory(spec, "fp64", 4, dict(free), cached, preset)
    assert lay.cache_excitation and dropped == ()
    lay, dropped = fit_shared_memory(spec, "fp64", 4, dict(free), full, preset)
    assert not lay.cache_excitation and lay.rotate and dropped == ("cache_excitation",)
    asked = {**free, "cache_excitation": True}
    lay, dropped = fit_shared_memory(spec, "fp64", 4, asked, cached - 1)
    assert lay.cache_excitation and lay.rotate and dropped == ("acc_shared",)
    # a caller's rotate=False drops a preset's cache rather than refusing
    lay, _ = fit_shared_memory(spec, "fp64", 4, {**free, "rotate": False}, None, preset)
    assert not lay.cache_excitation and not lay.rotate
    # a preset's spread goes with its cache, shed or dropped
    spread = {"cache_excitation": True, "spread_excitation": True}
    lay, dropped = fit_shared_memory(spec, "fp64", 4, dict(free), full, spread)
    assert dropped == ("cache_excitation", "spread_excitation") and not lay.spread_excitation
    lay, _ = fit_shared_memory(spec, "fp64", 4, {**free, "rotate": False}, None, spread)
    assert not lay.cache_excitation and not lay.spread_excitation
    # rotate is never shed under a cache the caller asked for: too small is refused
    lean = KernelLayout(4, cache_excitation=True, acc_shared=False).shared_bytes(spec, "fp64")
    with pytest.raises(ValueError, match=r"needs \d+ B of shared memory a block"):
        fit_shared_memory(spec, "fp64", 4, asked, lean - 1)
    # nor the cache under a spread the caller asked for (the preset's cache kept)
    lay, dropped = fit_shared_memory(
        spec, "fp64", 4, {**free, "spread_excitation": True}, cached, spread
    )
    assert lay.cache_excitation and lay.spread_excitation and lay.rotate
    # a caller's cache wins over a preset's rotate=False
    lay, _ = fit_shared_memory(spec, "fp64", 4, asked, None, {"rotate": False})
    assert lay.cache_excitation and lay.rotate


@pytest.mark.parametrize("precision", ["fp32", "fp64"])
@pytest.mark.parametrize("layout", [k for k in LAYOUTS if k != "default"] + ["default"])
def test_shared_bytes_are_the_tiles_the_kernel_declares(model, layout, precision):
    """KernelLayout.shared_bytes (what fit_shared_memory checks against a device's limit)
    is the sum of the shared tiles in the generated source, TX's 32 columns included."""
    import re

    spec = kernel_spec(model)
    lay = KernelLayout(4, **(LAYOUTS[layout] or {}))
    src = lay.source(spec, precision)
    consts = {name: int(v) for name, v in re.findall(r"^(BLOCK|NX) = (\d+)$", src, flags=re.M)}
    shapes = re.findall(
        r"wp\.tile_zeros\(shape=\((\w+), (\w+)\), dtype=REAL, storage='shared'\)", src
    )
    assert shapes and len(shapes) == src.count("wp.tile_zeros(")
    total = sum(int(consts.get(r, r)) * int(consts.get(c, c)) for r, c in shapes)
    assert lay.shared_bytes(spec, precision) == total * (4 if precision == "fp32" else 8)


@pytest.mark.parametrize("precision, tol", [("fp32", 5e-7), ("fp64", 2e-15)])
def test_sincos_turns_against_numpy(tmp_path, precision, tol):
    """The rotation form's sin/cos of 2 pi x (x in turns, any size, phase reduced in
    fp64) against NumPy, huge x included. fp32: the quarter angle's cast (half an ulp,
    <= 4.7e-8 rad) grows x4 through the two doublings, so ~4e-7 absolute; wp.sin of the
    fp32 angle in [0, 2 pi) the previous kernel used carries up to 2.4e-7 from its cast."""
    import importlib.util
    import sys

    import warp as wp

    real = "wp.float32" if precision == "fp32" else "wp.float64"
    src = "\n".join(
        [
            "import warp as wp",
            f"REAL = {real}",
            *sincos_turns_lines("sct", "REAL", 5 if precision == "fp32" else 9),
            "@wp.kernel",
            "def k(x: wp.array(dtype=wp.float64), out: wp.array2d(dtype=REAL)):",
            "    i = wp.tid()",
            "    s, c = sct(x[i])",
            "    out[0, i] = s",
            "    out[1, i] = c",
        ]
    )
    name = f"sct_test_{precision}"
    path = tmp_path / f"{name}.py"
    path.write_text(src + "\n")
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    rng = np.random.default_rng(3)
    x = np.concatenate(
        [
            np.linspace(-1.0, 1.0, 4001),
            rng.uniform(-1e6, 1e6, 2000),
            [0.0, 0.25, 0.5, 0.125, -0.375, 12345.678],
        ]
    )
    out = wp.zeros(
        (2, x.size), dtype=wp.float32 if precision == "fp32" else wp.float64, device="cpu"
    )
    wp.launch(
        mod.k, dim=x.size, inputs=[wp.array(x, dtype=wp.float64, device="cpu"), out], device="cpu"
    )
    got = out.numpy().astype(np.float64)
    u = x - np.round(x)  # the same reduction; NumPy's sin of the reduced angle is exact enough
    np.testing.assert_allclose(got[0], np.sin(2 * np.pi * u), rtol=0, atol=tol)
    np.testing.assert_allclose(got[1], np.cos(2 * np.pi * u), rtol=0, atol=tol)


def test_fp64_lanes_equal_one_thread(fp64_pair):
    """Same model, same arithmetic up to the order of a few sums (and, rotated, the
    excitation's sine and cosine to a few ulp): fp64 agrees to 1e-10."""
    one, four, opts = fp64_pair
    assert four.meta["lanes"] == 4 and one.meta["lanes"] == 1
    for knob, value in (opts or {}).items():
        assert four.meta["layout"][knob] == value, knob  # the layout asked for ran
    ok = one.stats["status"] == 0
    assert ok.sum() == N - 1 and one.stats["status"][5] == 2
    for k, v in one.stats.items():
        w = four.stats[k]
        if v.dtype.kind in "iub":
            assert np.array_equal(v, w), k
        elif k in ("torque_em_std", "torque_em_ripple"):
            # spreads of T_e (sqrt(E[T^2] - E[T]^2), max - min) are ~1e-4 of T_e: last-bit
            # differences of T_e show up amplified; compare on the scale of the mean torque
            scale = one.stats["torque_em_mean"][ok]
            assert np.all(np.abs(w[ok] - v[ok]) < 1e-9 * scale), k
        else:
            np.testing.assert_allclose(w[ok], v[ok], rtol=1e-10, atol=1e-12, err_msg=k)
    np.testing.assert_allclose(four.final_state[ok], one.final_state[ok], rtol=1e-9, atol=1e-13)
    for k, v in one.histories.items():
        np.testing.assert_allclose(four.histories[k], v, rtol=1e-9, atol=1e-12, err_msg=k)


def test_failed_instance_is_frozen_where_it_failed(fp64_pair):
    """The diverged instance stops at the start of its failing step in both layouts,
    while its block-mates keep integrating."""
    one, four, _ = fp64_pair
    assert four.stats["status"][5] == 2
    assert four.stats["fail_step"][5] == one.stats["fail_step"][5] >= 0
    np.testing.assert_allclose(four.final_state[5], one.final_state[5], rtol=1e-9, atol=1e-13)


@pytest.mark.parametrize("opts", list(LAYOUTS.values()), ids=list(LAYOUTS))
def test_fp32_lanes_within_integrator_tolerances(params, inputs, fp64_one, opts):
    ref = fp64_one.stats
    s = _run(params, inputs, "fp32", 4, opts).stats
    ok = ref["status"] == 0
    assert np.array_equal(s["status"], ref["status"])
    for k in ("H_sp", "H_rp", "H_sp_mean", "H_rp_mean"):
        assert np.max(np.abs(s[k][ok] - ref[k][ok])) < 0.005, k
    assert np.max(np.abs(s["stator_current_rms"][ok] / ref["stator_current_rms"][ok] - 1)) < 2e-3
    assert np.max(np.abs(s["mesh_force_max"][ok] / ref["mesh_force_max"][ok] - 1)) < 5e-3


def test_lanes_resume_across_chunks(params, inputs, fp64_pair):
    """Chunked launches (state and accumulators carried between them) change nothing."""
    _, one, opts = fp64_pair
    chunked = ws.simulate(
        params,
        inputs,
        device="cpu",
        precision="fp64",
        lanes=4,
        history=HIST,
        chunk_steps=171,  # odd: launches start on steps of either parity
        layout_options=opts,
        **KW,
    )
    for k, v in one.stats.items():
        assert np.array_equal(v, chunked.stats[k], equal_nan=True), k


def test_bad_lane_count_is_refused(params):
    inp = ws.InstanceInputs.nominal(params, 2)
    for bad in (0, 9, 2.5):
        with pytest.raises(ValueError, match="lanes must be an integer 1..8"):
            ws.simulate(params, inp, device="cpu", lanes=bad, duration=0.001, dt=1e-5)


def test_lane_defaults_from_the_environment(monkeypatch):
    """WARP_SCSG_LANE_DEFAULTS replaces LANE_DEFAULTS (a benchmark's candidate layout
    through the whole stack); the one-thread layout and knobs set by the caller keep
    theirs, and a bad value is refused naming the variable."""
    from warp_scsg.kernels.rk4 import LANE_DEFAULTS_ENV, lane_defaults

    monkeypatch.setenv(LANE_DEFAULTS_ENV, '{"native_publish": true, "stats_gather": true}')
    lay = KernelLayout(4)
    assert lay.native_publish and lay.stats_gather and lay.rotate == LANE_DEFAULTS["rotate"]
    assert KernelLayout(4, native_publish=False).native_publish is False
    assert KernelLayout(1).native_publish is False
    # stats_shared asked for: the gather (of the global accumulators) is not applied
    assert KernelLayout(4, stats_shared=True).stats_gather is False
    assert "np" in lay.module_name(kernel_spec(get_model(ws.load_params())), "fp32")
    for bad, msg in (
        ("[1]", "not a JSON object"),
        ("{", "not a JSON object"),
        ('{"rotation": true}', r"unknown knobs \['rotation'\]"),
        ('{"rotate": 1}', "rotate must be a bool"),
        ('{"balance": true}', "balance must be a str"),
    ):
        monkeypatch.setenv(LANE_DEFAULTS_ENV, bad)
        with pytest.raises(ValueError, match=msg):
            lane_defaults()
    monkeypatch.delenv(LANE_DEFAULTS_ENV)
    assert lane_defaults() == LANE_DEFAULTS


def test_excitation_knob_chain_under_other_defaults(monkeypatch):
    """With the cache and its spread on by default, a caller's rotate=False or
    cache_excitation=False takes what needs it along; with rotate off by default, a
    caller's cache (or spread) brings rotate back; a spread alone in the defaults
    brings the cache."""
    from warp_scsg.kernels.rk4 import LANE_DEFAULTS_ENV, lane_defaults

    monkeypatch.setenv(LANE_DEFAULTS_ENV, '{"cache_excitation": true, "spread_excitation": true}')
    assert KernelLayout(4).spread_excitation and KernelLayout(4).cache_excitation
    lay = KernelLayout(4, rotate=False)
    assert (lay.rotate, lay.cache_excitation, lay.spread_excitation) == (False, False, False)
    lay = KernelLayout(4, cache_excitation=False)
    assert lay.rotate and not lay.cache_excitation and not lay.spread_excitation
    monkeypatch.setenv(LANE_DEFAULTS_ENV, '{"rotate": false}')
    assert KernelLayout(4).cache_excitation is False
    for asked in ({"cache_excitation": True}, {"spread_excitation": True}):
        lay = KernelLayout(4, **asked)
        assert lay.rotate and lay.cache_excitation, asked
    monkeypatch.setenv(LANE_DEFAULTS_ENV, '{"spread_excitation": true}')
    merged = lane_defaults()
    assert merged["cache_excitation"] and merged["rotate"]
    monkeypatch.setenv(LANE_DEFAULTS_ENV, '{"spread_excitation": true, "rotate": false}')
    with pytest.raises(ValueError, match="cache_excitation needs rotate"):
        lane_defaults()


def test_throughput_layout_flags():
    from benchmarks.throughput import layout_flags

    assert layout_flags("ga+np") == {"stats_gather": True, "native_publish": True}
    assert layout_flags("") == {}
    with pytest.raises(SystemExit, match="unknown flag 'v'"):
        layout_flags("v")  # shared_own is not a LANE_DEFAULTS knob


def test_lane_defaults_refuse_what_no_layout_can_be(monkeypatch):
    from warp_scsg.kernels.rk4 import LANE_DEFAULTS_ENV, lane_defaults

    for bad, msg in (
        ('{"balance": "evel"}', "WARP_SCSG_LANE_DEFAULTS: balance must be one of"),
        ('{"stats_shared": true, "stats_gather": true}', "exclude each other"),
    ):
        monkeypatch.setenv(LANE_DEFAULTS_ENV, bad)
        with pytest.raises(ValueError, match=msg):
            lane_defaults()


@pytest.mark.parametrize("layout", ["default", "gather", "stats", "spread", "spread_stats"])
def test_load_sharing_flushes_of_both_stages_agree(params, layout):
    """Over 0.102 s (three periods of the stage-4 mesh) both planetary stages end mesh
    cycles and flush their load sharing; the flush (its entries read at once, then
    written) gives the same LSC statistics in 4 lanes as in one thread (fp64)."""
    inputs = varied_inputs(params, 4, seed=3)
    kw = dict(device="cpu", precision="fp64", duration=0.1018, dt=2e-5, window_start=0.0)
    one = ws.simulate(params, inputs, lanes=1, **kw)
    four = ws.simulate(params, inputs, lanes=4, layout_options=LAYOUTS[layout], **kw)
    cycles = np.asarray(one.stats["n_cycles"])
    assert cycles.shape == (4, 2) and (cycles[:, 0] >= 10).all() and (cycles[:, 1] >= 1).all()
    assert np.array_equal(np.asarray(four.stats["n_cycles"]), cycles)
    for k in ("H_sp", "H_rp", "H_sp_mean", "H_rp_mean"):
        np.testing.assert_allclose(four.stats[k], one.stats[k], rtol=1e-10, err_msg=k)
