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


def test_runner_passes_the_study_layout(monkeypatch, tmp_path):
    seen: list[str] = []
    real = warp_scsg.simulate

    def spy(params, inputs, **kw):
        seen.append(kw["layout"])
        return real(params, inputs, **kw)

    monkeypatch.setattr(warp_scsg, "simulate", spy)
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
    with pytest.raises(StudyError, match=r"simulation\.layout"):
        runner.run_study(loads_study(STUDY), tmp_path / "x", progress=False, layout="quick")
    assert not (tmp_path / "x").exists()


def test_cli_offers_exactly_the_presets(tmp_path, capsys):
    from warp_scsg.cli import build_parser, main

    out = str(tmp_path / "o")
    args = build_parser().parse_args(["study", "run", "--out", out, "--layout", "throughput"])
    assert args.layout == "throughput"
    assert build_parser().parse_args(["study", "run", "--out", out]).layout is None
    assert main(["study", "run", "--out", out, "--layout", "fastest"]) == 2
    err = capsys.readouterr().err
    assert "--layout" in err and all(name in err for name in LAYOUT_PRESETS)
    assert not (tmp_path / "o").exists()
