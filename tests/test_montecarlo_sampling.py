"""Distributions, designs (random, LHS, Sobol, Saltelli), seeding and instance layout."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import warp_scsg
from warp_scsg.montecarlo import mapping, sampling
from warp_scsg.montecarlo.distributions import Distribution, DistributionError, ppf_columns
from warp_scsg.montecarlo.study import loads_study


def study(method="lhs", n=8, crn=True, speeds=(1.0, 3.0)):
    return loads_study(
        f"""
[study]
name = "s"
instances_per_point = {n}
[sampling]
method = "{method}"
common_random_numbers = {"true" if crn else "false"}
[sweep]
traction_speed = {list(speeds)}
[tolerances]
grade = 6
[tolerances.pin_error]
tangential_um = 10
"""
    )


@pytest.fixture(scope="module")
def params():
    return warp_scsg.load_params()


def design(params, entropy=5, **kw):
    st = study(**kw)
    plan = mapping.build_plan(st, params)
    return sampling.build_design(st, plan, entropy), plan


# -------------------------------------------------------------- distributions
U = (np.arange(10_000) + 0.5) / 10_000


@pytest.mark.parametrize(
    "kind, kw, ref",
    [
        ("normal", dict(mean=2.0, sd=0.5), stats.norm(2.0, 0.5)),
        ("uniform", dict(low=-1.0, high=3.0), stats.uniform(-1.0, 4.0)),
        ("lognormal", dict(median=1.5, sigma=0.2), stats.lognorm(0.2, scale=1.5)),
        (
            "truncnormal",
            dict(mean=1.0, sd=0.1, low=0.9, high=1.3),
            stats.truncnorm(-1.0, 3.0, loc=1.0, scale=0.1),
        ),
        ("halfnormal", dict(sd=3.0), stats.halfnorm(scale=3.0)),
        ("rayleigh", dict(sd=2.0), stats.rayleigh(scale=2.0)),
    ],
)
def test_inverse_cdf_matches_scipy(kind, kw, ref):
    d = Distribution.make(kind, **kw)
    assert np.allclose(d.ppf(U), ref.ppf(U), rtol=1e-9, atol=1e-12)
    assert d.mean() == pytest.approx(ref.mean(), rel=1e-9)
    lo, hi = d.support()
    assert lo <= d.ppf(U).min() and hi >= d.ppf(U).max()


def test_clipping_bounds_the_support():
    d = Distribution.make("normal", mean=0.0, sd=1.0)
    lo, hi = d.support()
    assert -7.1 < lo < -7.0 and 7.0 < hi < 7.1  # u clipped to [1e-12, 1 - 1e-12]
    assert np.isfinite(d.ppf(np.array([0.0, 1.0]))).all()
    assert Distribution.make("fixed", value=3.0).n_dims == 0
    assert np.all(Distribution.make("fixed", value=3.0).ppf(U[:3]) == 3.0)
    ph = Distribution.make("phase").ppf(U)
    assert ph.min() >= 0 and ph.max() < 2 * math.pi


@pytest.mark.parametrize(
    "kind, kw, word",
    [
        ("normal", dict(mean=0.0), "sd: missing"),
        ("normal", dict(mean=0.0, sd=-1.0), "sd: must be > 0"),
        ("normal", dict(mean=0.0, sd=1.0, low=0.0), "low: not a parameter"),
        ("uniform", dict(low=1.0, high=1.0), "below high"),
        ("lognormal", dict(median=0.0, sigma=1.0), "median"),
        ("truncnormal", dict(mean=0.0, sd=1.0, low=40.0, high=41.0), "no probability"),
        ("normal", dict(mean=math.inf, sd=1.0), "finite"),
        ("weibull", {}, "unknown"),
    ],
)
def test_bad_distribution_parameters(kind, kw, word):
    with pytest.raises(DistributionError, match=word):
        Distribution.make(kind, **kw)


# ------------------------------------------------------------------- designs
def test_design_reproducible_and_seed_dependent(params):
    a, _ = design(params, entropy=5)
    b, _ = design(params, entropy=5)
    c, _ = design(params, entropy=6)
    assert a.digest() == b.digest() and np.array_equal(a.U, b.U)
    assert a.digest() != c.digest()
    assert a.U.dtype == np.float64 and not a.U.flags.writeable


def test_latin_hypercube_is_stratified(params):
    d, plan = design(params, n=16)
    strata = np.floor(d.U * 16).astype(int)
    for j in range(plan.n_factors):
        assert sorted(strata[:, j]) == list(range(16))


def test_sobol_is_a_net(params):
    d, plan = design(params, method="sobol", n=8)
    strata = np.floor(d.U * 8).astype(int)
    for j in range(plan.n_factors):
        assert sorted(strata[:, j]) == list(range(8))


def test_random_design(params):
    d, plan = design(params, method="random", n=50)
    assert d.U.shape == (50, plan.n_factors)
    assert 0.0 < d.U.min() and d.U.max() < 1.0


def test_common_random_numbers_layout(params):
    d, _ = design(params, n=4, crn=True)
    assert d.n_instances == 8 and d.U.shape[0] == 4
    assert np.array_equal(d.rows([1]), d.rows([5]))  # sample 1 at both sweep points
    assert list(d.point_of([0, 3, 4, 7])) == [0, 0, 1, 1]
    assert list(d.sample_of([0, 3, 4, 7])) == [0, 3, 0, 3]
    e, _ = design(params, n=4, crn=False)
    assert e.U.shape[0] == 8 and not np.array_equal(e.rows([1]), e.rows([5]))
    with pytest.raises(IndexError):
        d.rows([8])


def test_saltelli_design_size(params):
    d, plan = design(params, method="saltelli", n=4, speeds=(3.0,))
    G = len(plan.groups)
    assert d.n_per_point == 4 * (G + 2) and d.U.shape == (4 * (G + 2), plan.n_factors)
    prob = sampling.saltelli_problem(plan)
    assert prob["num_vars"] == plan.n_factors and len(set(prob["groups"])) == G


def test_fresh_entropy():
    a, b = sampling.fresh_entropy(), sampling.fresh_entropy()
    assert a != b and a > 2**64
    ss = sampling.block_seed(a, 0)
    assert ss.entropy == a and ss.spawn_key == (1, 0)


def test_ppf_columns_is_one_ppf_call_a_column_bit_for_bit():
    """The columns of one elementwise kind go through the inverse CDF together; every
    value is the very one of the column's own Distribution.ppf call (a fixed value where
    the column index is negative)."""
    D = Distribution.make
    dists = (
        D("normal", mean=0.0, sd=1.3e-6),
        D("normal", mean=1.0, sd=0.05),
        D("truncnormal", mean=1.0, sd=0.1, low=0.7, high=1.3),
        D("uniform", low=-2.0e-6, high=3.0e-6),
        D("lognormal", median=2.0, sigma=0.3),
        D("halfnormal", sd=4e-6),
        D("rayleigh", sd=5e-6),
        D("phase"),
        D("fixed", value=0.25),
        D("fixed", value=7.0),
        D("phase"),
    )
    columns = (3, 0, 5, 1, 2, 4, 7, 6, 8, -1, 9)
    U = np.random.default_rng(7).random((257, 10))
    U[0, :] = 0.0  # the clipped ends
    U[1, :] = 1.0
    got = ppf_columns(dists, U, columns)
    for j, (col, d) in enumerate(zip(columns, dists, strict=True)):
        want = np.full(U.shape[0], d.p("value")) if col < 0 else d.ppf(U[:, col])
        assert np.array_equal(got[:, j], want), (j, d.kind)


def test_inputs_drawn_in_blocks_on_threads_are_one_call_bit_for_bit(monkeypatch):
    """Prepared.inputs_for draws a long instance list in blocks on host threads and
    joins them in order: every array equals the one call over all instances (the
    default study's designs and tolerances, pitch tables included)."""
    from warp_scsg import devices
    from warp_scsg.montecarlo import preparation
    from warp_scsg.montecarlo.cli import _load

    prep = preparation.prepare(_load(None, 20), entropy=11)
    inst = np.arange(prep.design.n_instances)[::-1][:150]  # any order, several designs
    monkeypatch.setattr(preparation, "INPUT_THREADS", 1)
    whole = prep.inputs_for(inst)
    monkeypatch.setattr(preparation, "INPUT_THREADS", 4)
    monkeypatch.setattr(preparation, "INPUT_BLOCK", 16)
    monkeypatch.setattr(devices, "usable_cores", lambda: 4)
    blocks = prep.inputs_for(inst)
    assert set(blocks) == set(whole) and "pitch_deviation" in whole
    for k, v in whole.items():
        assert blocks[k].shape == v.shape and np.array_equal(blocks[k], v), k
