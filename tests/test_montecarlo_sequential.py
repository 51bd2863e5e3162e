"""The decided allocation answer: per-gearbox exceedance, Clopper-Pearson and ISO 16269-6
decisions, sequential sampling into a store of unequal cells, resume and replay."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import history_toml, summary_point, tolerances_toml

from warp_scsg.montecarlo import runner, statistics
from warp_scsg.montecarlo.store import StudyStore, open_results
from warp_scsg.montecarlo.study import StudyError, loads_study

SEQ = f"""
[study]
name = "sequential"
seed = 5
instances_per_point = 4
[sampling]
method = "random"
[sweep]
traction_speed = [2.0, 4.0]
grade = [5, 8]
[simulation]
duration = 0.05
device = "cpu"
{history_toml(50)}{tolerances_toml()}[tolerances.pitch]
[statistics]
target_exceedance = 0.3
confidence = 0.9
max_instances_per_point = 12
[statistics.limits]
K_gamma = 1.12
"""


# ------------------------------------------------------------------ the numbers
def test_clopper_pearson_is_scipys_exact_interval():
    # 0 of 72: the upper 97.5 % bound 1 - 0.025^(1/72) = 0.04994, the first n below 5 %
    lo, hi = statistics.clopper_pearson(0, 72, 0.95)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 72), rel=1e-9)
    assert statistics.clopper_pearson(0, 71, 0.95)[1] > 0.05
    # 5 of 20 at 95 %: 0.0866-0.4910 (Clopper & Pearson 1934's exact limits)
    lo, hi = statistics.clopper_pearson(5, 20, 0.95)
    assert (round(lo, 4), round(hi, 4)) == (0.0866, 0.4910)


@pytest.mark.parametrize(
    "n, p, conf, k",
    # ISO 16269-6:2014 Table C.1 (one-sided, sigma unknown), e.g. Natrella's k factors
    [(20, 0.95, 0.95, 2.396), (10, 0.95, 0.95, 2.911), (50, 0.99, 0.95, 2.863)],
)
def test_normal_tolerance_factor_matches_the_standards_table(n, p, conf, k):
    lo, up = statistics.normal_tolerance_bounds(0.0, 1.0, n, 1.0 - p, conf)
    assert up == pytest.approx(k, abs=1e-3)
    assert lo < up


def test_k_gamma_is_the_largest_planets_mean_share():
    F = np.ones((2, 22))
    F[0, 6:10] = [1.3, 0.9, 0.9, 0.9]  # stage 3 sun-planet: 1.3 / 1.0
    F[0, 18:22] = [2.0, 2.0, 2.0, 2.0]  # stage 4 ring-planet: equal shares
    F[1, 14:18] = [0.0, 0.0, 0.0, 0.0]  # no force: undefined
    kg = statistics.k_gamma(F)
    assert kg["K_gamma_sp"][0].tolist() == pytest.approx([1.3, 1.0])
    assert kg["K_gamma_rp"][0].tolist() == pytest.approx([1.0, 1.0])
    assert np.isnan(kg["K_gamma_sp"][1, 1])
    with pytest.raises(ValueError, match="mesh_force_mean"):
        statistics.k_gamma(np.ones((2, 21)))


def test_a_gearbox_exceeds_when_any_stage_does():
    a = {
        "K_gamma_sp": np.array([[1.1, 1.1], [1.25, 1.0], [1.1, 1.1]]),
        "K_gamma_rp": np.array([[1.1, 1.19], [1.0, 1.0], [1.1, 1.3]]),
    }
    z, undefined = statistics.gearbox_margin(a, dict.fromkeys(a, 1.2))
    assert undefined == [] and (z > 0).tolist() == [False, True, True]
    # the margin is the worst coefficient's ((Q - 1) / (limit - 1))^(2/3) - 1
    assert z[1] == pytest.approx((0.25 / 0.2) ** (2 / 3) - 1)
    assert z[0] == pytest.approx((0.19 / 0.2) ** (2 / 3) - 1)
    # a stage undefined in every gearbox is named and left out; one gearbox's NaN voids it
    a["K_gamma_sp"][:, 1] = np.nan
    a["K_gamma_rp"][0, 0] = np.nan
    z, undefined = statistics.gearbox_margin(a, dict.fromkeys(a, 1.2))
    assert undefined == ["K_gamma_sp[stage4]"] and np.isnan(z[0]) and z[2] > 0


def test_decide_cell_bases():
    target, level = 0.05, 0.95
    # 0 of 80 passes on Clopper-Pearson; 20 of 40 fails on it
    assert statistics.decide_cell({"n": 80, "k": 0}, target, level)["basis"] == "clopper-pearson"
    fail = statistics.decide_cell({"n": 40, "k": 20}, target, level)
    assert fail["status"] == "fail" and fail["ci"][0] > target
    # 0 of 24 straddles; normal margins far below 0 decide it on ISO 16269-6
    z = np.random.default_rng(1).normal(-2.0, 0.3, 24)
    m = {"n": 24, "k": 0, "z_mean": z.mean(), "z_sd": z.std(ddof=1), "normality_p": 0.5}
    d = statistics.decide_cell(m, target, level)
    assert d["status"] == "pass" and d["basis"] == statistics.BASIS_NORMAL
    assert d["normal"]["upper"] < 0
    # the same margins rejected as normal, or too few of them, leave it undecided
    assert statistics.decide_cell({**m, "normality_p": 0.01}, target, level)["status"] == (
        "undecided"
    )
    few = {**m, "n": statistics.NORMAL_MIN_N - 1}
    assert statistics.decide_cell(few, target, level)["status"] == "undecided"


def _summary(cells, looks=1):
    """A summary of points: (grade, pin, speed, n, k)."""
    pts = []
    for p, (g, T, v, n, k) in enumerate(cells):
        pts.append(
            summary_point(
                p,
                g,
                T,
                v,
                n,
                gearbox={
                    "quantity": "K_gamma",
                    "undefined": [],
                    "by_limit": {
                        "study": {"n": n, "k": k},
                        "1.25": {"n": n, "k": 0},
                    },
                },
            )
        )
    return {
        "design_axes": ["grade", "pin_tolerance_um"],
        "points": pts,
        "decision": {
            "confidence": 0.95,
            "quantity": "K_gamma",
            "limit": 1.2,
            "answer_limits": [1.25],
            "looks": looks,
            "ovality": {"drawn": True, "tolerance_um": [20.0, 20.0]},
        },
    }


def test_the_answer_is_decided_when_every_preferred_design_fails():
    cells = [
        (5, 10.0, 3.0, 80, 0),  # pass
        (5, 10.0, 5.0, 80, 0),
        (6, 10.0, 3.0, 40, 20),  # fail at 3 m/min
        (6, 10.0, 5.0, 20, 0),  # undecided, but its design failed
        (5, 30.0, 3.0, 40, 2),  # undecided
        (5, 30.0, 5.0, 80, 0),
    ]
    a = statistics.allocation(_summary(cells), 0.05)
    st = {(d["grade"], d["pin_tolerance_um"]): d["status"] for d in a["designs"]}
    assert st == {(5, 10.0): "pass", (6, 10.0): "fail", (5, 30.0): "undecided"}
    # grade 6 fails; grade 5 at 30 um would be preferred to 5 at 10 um and is undecided
    ans = a["answer"]
    assert ans["design"] == {"grade": 5, "pin_tolerance_um": 10.0} and not ans["decided"]
    assert [r["status"] for r in a["rows"]][:4] == ["pass", "pass", "fail", "undecided"]
    text = statistics.format_answer(a)
    assert "grade 5, pin tolerance 10 um (NOT decided at 95 % confidence" in text
    assert "ring ovality: drawn, 2A within 20 / 20 um" in text
    cells[4] = (5, 30.0, 3.0, 40, 30)
    a = statistics.allocation(_summary(cells), 0.05)
    assert a["answer"]["decided"] and a["answer"]["basis"] == "clopper-pearson"
    # the answer at another limit, from the same gearboxes: none exceeds 1.25, but only
    # the cells of 80 show it; grade 6 is then undecided, so grade 5 is not decided there
    at = a["at_limits"]["1.25"]
    assert at["limit"] == 1.25
    assert at["answer"]["design"] == {"grade": 5, "pin_tolerance_um": 10.0}
    assert not at["answer"]["decided"]
    assert {d["status"] for d in at["designs"]} == {"pass", "undecided"}
    assert a["depends_on"]["limits"]["1.25"] == {
        "design": at["answer"]["design"],
        "decided": False,
    }


def test_bonferroni_widens_each_look():
    one = statistics.allocation(_summary([(5, 10.0, 3.0, 72, 0)]), 0.05)
    three = statistics.allocation(_summary([(5, 10.0, 3.0, 72, 0)], looks=3), 0.05)
    assert one["level"] == 0.95 and three["level"] == pytest.approx(1 - 0.05 / 3)
    assert one["rows"][0]["status"] == "pass" and three["rows"][0]["status"] == "undecided"


# ------------------------------------------------------------------- the study
def test_sequential_keys_and_their_checks():
    st = loads_study(SEQ)
    s = st.statistics
    assert s.sequential and s.looks(4) == 3 and s.look_sizes(4) == (4, 8, 12)
    assert loads_study(st.to_toml()).statistics == s
    inc = loads_study(
        SEQ.replace(
            "max_instances_per_point = 12", "max_instances_per_point = 12\nincrement_per_point = 5"
        )
    )
    assert inc.statistics.look_sizes(4) == (4, 9, 12)
    for edit, message in (
        (('method = "random"', 'method = "lhs"'), "sampling.method: a sequential study"),
        (("max_instances_per_point = 12", "max_instances_per_point = 3"), "below the first"),
        (("confidence = 0.9", "confidence = 1.0"), "statistics.confidence"),
        (("K_gamma = 1.12", "H_rp = 1.12"), "statistics.limits: the answer compares K_gamma"),
        (("target_exceedance = 0.3\n", ""), "needs|target"),
    ):
        with pytest.raises(StudyError, match=message):
            loads_study(SEQ.replace(*edit))
    h = loads_study(
        SEQ.replace("K_gamma = 1.12", "H_rp = 1.12").replace(
            "[statistics]\n", '[statistics]\nlimit_quantity = "H"\n'
        )
    )
    assert h.statistics.limit_quantity == "H"


def _seq_one_speed():
    return loads_study(SEQ.replace("traction_speed = [2.0, 4.0]", "traction_speed = [4.0]"))


def test_a_sequential_study_decides_and_replays(tmp_path, monkeypatch):
    """Cells grow only while undecided, by the planned looks; a cell's instances are the
    prefix of its slots, the same gearbox j in every cell; replay runs any of them. Run
    again with each look's part-wave first (a device of 3 instances a wave), the store
    is the same, bit for bit."""
    full = tmp_path / "full"
    rep = runner.run_study(_seq_one_speed(), full, cpu_workers=1, progress=False)
    assert rep.finished and rep.complete and rep.n_instances == 24
    store = StudyStore.open(full)
    held: dict[int, list[tuple[int, int]]] = {}
    for b in store.scan():
        p = b.start // 12
        assert b.stop <= (p + 1) * 12
        held.setdefault(p, []).append((b.start - 12 * p, b.stop - 12 * p))
    for ranges in held.values():  # prefixes 0..n-1, grown by the looks 4, 8, 12
        ranges.sort()
        assert ranges[0][0] == 0
        assert all(a == b for (_x, a), (b, _y) in zip(ranges, ranges[1:], strict=False))
        assert {b for _a, b in ranges} <= {4, 8, 12}
    s = statistics.summarize(full, with_sensitivity=False)
    assert s["complete"] and s["decision"]["looks"] == 3
    rows = s["allocation"]["rows"]
    failed = {r["grade"] for r in rows if r["status"] == "fail"}
    for r in rows:  # a cell stops when decided, when its design failed, or at the budget
        assert r["status"] != "undecided" or r["grade"] in failed or r["n"] == 12
    # common random numbers over the budget's slots: gearbox 1 of both designs
    ds = open_results(full)
    pins = ds["in_pin_error_tangential"].sel(instance=[1, 13]).values
    assert np.array_equal(pins[0], pins[1])
    last = int(ds["instance"].values[-1])
    assert runner.replay_instance(full, last).identical()

    from warp_scsg.montecarlo import looks

    split, orig = [], looks.part_wave_first
    monkeypatch.setattr(runner, "_instances_per_wave", lambda *a: 3)
    monkeypatch.setattr(
        looks, "part_wave_first", lambda t, w: split.append(orig(t, w)) or split[-1]
    )
    again = tmp_path / "again"
    runner.run_study(_seq_one_speed(), again, cpu_workers=1, progress=False)
    assert split and all(len(s) == 2 for s in split)  # every look ran as two launches
    b = open_results(again)
    assert set(b.data_vars) == set(ds.data_vars)
    for v in ds.data_vars:
        assert np.array_equal(ds[v].values, b[v].values, equal_nan=ds[v].dtype.kind == "f"), v


@pytest.mark.slow
def test_a_stopped_sequential_study_resumes_to_the_same_store(tmp_path):
    st = _seq_one_speed()
    full, part = tmp_path / "full", tmp_path / "part"
    runner.run_study(st, full, cpu_workers=1, progress=False)
    rep = runner.run_study(st, part, cpu_workers=1, progress=False, max_batches=1)
    assert not rep.finished and not rep.complete
    assert not statistics.summarize(part, with_sensitivity=False)["complete"]
    rep = runner.resume_study(part, cpu_workers=1, progress=False)
    assert rep.finished and rep.n_computed > 0
    a, b = open_results(full), open_results(part)
    assert list(a["instance"].values) == list(b["instance"].values)
    for v in ("H_rp", "mesh_force_mean", "status"):
        assert np.array_equal(a[v].values, b[v].values), v


def test_instances_scales_a_sequential_study_as_a_whole():
    from warp_scsg.montecarlo.cli import _load

    st = _load(None, 1000)  # the default study: looks 20, 40, 60 become 1000, 2000, 3000
    s = st.statistics
    assert st.instances_per_point == 1000 and s.look_sizes(1000) == (1000, 2000, 3000)


def test_part_wave_runs_first_as_a_launch_of_its_own():
    """A look of 18 cells of 556 on a device of 8448 instances a wave: 10,008 = one full
    wave + 1560; the three trailing cells (1668 >= 1560) run first, the 15 others (8340
    <= 8448) in one wave after them; every range once, whole."""
    from warp_scsg.montecarlo.looks import part_wave_first

    cells = [(556 * k, 556 * (k + 1)) for k in range(18)]
    out = part_wave_first([cells], 8448)
    assert out == [cells[15:], cells[:15]]
    assert sum(b - a for a, b in out[1]) <= 8448
    # no wave known, a launch within one wave, or whole waves: unchanged
    assert part_wave_first([cells], None) == [cells]
    assert part_wave_first([cells], 20_000) == [cells]
    assert part_wave_first([cells], 556 * 6) == [cells]
    # one range cannot be split: unchanged
    assert part_wave_first([[(0, 10_008)]], 8448) == [[(0, 10_008)]]


def test_budget_spent_needs_every_cell_at_its_last_look():
    """Cells of 12 slots, looks 4, 8, 12: spent only once every cell holds all 12 (the
    ranges of its batches, in any split), so the final decision can be skipped."""
    from types import SimpleNamespace

    from warp_scsg.montecarlo.looks import budget_spent

    stats = SimpleNamespace(look_sizes=lambda first: (4, 8, 12))
    prep = SimpleNamespace(
        study=SimpleNamespace(statistics=stats, instances_per_point=4),
        design=SimpleNamespace(n_per_point=12, n_points=2),
    )
    assert budget_spent(prep, [(0, 12), (12, 24)])
    assert budget_spent(prep, [(0, 4), (4, 12), (12, 20), (20, 24)])
    assert not budget_spent(prep, [(0, 12), (12, 20)])  # cell 1 at its second look
    assert not budget_spent(prep, [(0, 12)])
    assert not budget_spent(prep, [(0, 4), (8, 12), (12, 24)])  # a gap in cell 0
