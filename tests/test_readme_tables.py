"""The README's benchmark tables are the ones generated from benchmarks/results."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import readme_table  # noqa: E402


def test_readme_tables_are_current(capsys):
    rc = readme_table.main(
        ["--results", str(ROOT / "benchmarks" / "results"), "--check", str(ROOT / "README.md")]
    )
    assert rc == 0, capsys.readouterr().out


def test_splice_replaces_only_the_marked_block():
    start, end = readme_table.MARKERS
    text = f"intro\n{start}\nold table\n{end}\noutro\n"
    assert readme_table.splice(text, "new") == f"intro\n{start}\nnew\n{end}\noutro\n"
    with pytest.raises(ValueError, match="no <!-- BENCHMARK-TABLE -->"):
        readme_table.splice("no markers here", "new")


def _write_run(
    folder: Path,
    stamp: str,
    card: str,
    steps: int | None = None,
    settled: bool | None = None,
    override=None,
    summary: dict | None = None,
):
    """A minimal GPU throughput JSON at ``folder/throughput_x_<stamp>.json`` (``stamp``
    'YYYY-MM-DDTHHMM'), as (path, run): windows of ``steps`` (None: set by the target
    time), ``window_settled`` where given, ``override`` as its lane defaults replaced."""
    model: dict = {"dt": 2e-5}
    if steps is not None:
        model.update(window_steps=steps, window_simulated_s=steps * 2e-5)
    if settled is not None:
        model["window_settled"] = settled
    r = {
        "kind": "gpu",
        "environment": {"date": f"{stamp[:13]}:{stamp[13:]}", "nvidia_smi": {"name": card}},
        "summary": summary or {"speedup_vs_jax_at_best": 1.0, "warp_best": {"n": 1}},
        "model": model,
        **({"lane_defaults_override": override} if override else {}),
    }
    path = folder / f"throughput_x_{stamp}.json"
    path.write_text(json.dumps(r))
    return path, r


def test_a_settled_run_is_the_cards_table_run(tmp_path):
    """Of one card's runs, one timed over settled windows is shown before a newer one
    timed over shorter windows or none, the package's own kernel before a run with its
    lane defaults replaced, and the table says which kind of window it shows."""
    from benchmarks import readme_table

    def run(hhmm, steps=None, settled=None, override=None):
        card = "NVIDIA H100 80GB HBM3"
        return _write_run(tmp_path, f"2026-12-16T{hhmm}", card, steps, settled, override)

    def picked():
        (p,) = readme_table.latest_gpu_per_card(tmp_path)
        return p[0].name[-9:-5]

    settled = run("0900", 5090, True)
    run("1000")  # newer, target-time windows
    run("1010", 50, False)  # newer, a fixed minimum that is too short
    run("1020", 3394)  # newer, fixed minimum of a file before window_settled: short
    assert picked() == "0900"
    assert "at least 5090 steps" in readme_table.render(settled, None)
    run("1100", 5090, True, override='{"stats_gather": true}')
    assert picked() == "0900"  # the package's own kernel first
    run("1200", 5200, True)
    assert picked() == "1200"
    text = readme_table.render(run("1300", 50, False), None)
    assert "may be biased up" in text and "fewer than the" in text
    assert "short windows: biased up" in readme_table.render(run("1400"), None)


def test_a_preset_run_gets_its_own_block(tmp_path):
    """A settled run whose lane defaults were replaced by a named preset's knobs is shown
    after the default kernel's, headed with the preset; another override, or a preset
    run over short windows, is not."""
    from warp_scsg.simulate import LAYOUT_PRESETS

    def run(hhmm, override, steps=5090):
        stamp = f"2026-12-17T{hhmm}"
        return _write_run(tmp_path, stamp, "NVIDIA H200", steps, steps >= 5090, override)

    preset = dict(LAYOUT_PRESETS["throughput"])
    run("0900", None)
    assert readme_table.latest_preset_per_card(tmp_path) == []
    run("1000", {"stats_gather": True})  # no preset
    run("1100", preset, steps=50)  # a preset, but short windows
    assert readme_table.latest_preset_per_card(tmp_path) == []
    want = run("1200", preset)
    run("1300", json.dumps(preset), steps=50)
    assert readme_table.preset_of(want[1]) == "throughput"
    assert readme_table.preset_of({"lane_defaults_override": json.dumps(preset)}) == "throughput"
    assert readme_table.latest_preset_per_card(tmp_path) == [("throughput", want)]
    text = readme_table.render_all(tmp_path)
    default_at = text.index("Targets of issue 7 on NVIDIA H200 (")
    preset_at = text.index("Targets of issue 7 on NVIDIA H200 with the `throughput` preset")
    assert default_at < preset_at and 'layout = "throughput"' in text


def test_a_preset_run_that_is_the_cards_table_run_is_shown_once(tmp_path):
    """Where a card's only settled run is a preset's, it is the card's table run (settled
    windows rank first), headed with its preset, and not repeated as a preset block."""
    from warp_scsg.simulate import LAYOUT_PRESETS

    summary = {
        "speedup_vs_jax_at_best": 11.0,
        "speedup_vs_jax_by_n": {"100": 7.0, "1000000": 11.0},
        "warp_best": {"n": 300000},
    }
    preset = dict(LAYOUT_PRESETS["throughput"])
    _write_run(tmp_path, "2026-12-17T1231", "NVIDIA H100", 5090, None, preset, summary)
    # older, the package's kernel, target-time windows only
    _write_run(tmp_path, "2026-12-13T0809", "NVIDIA H100", summary=summary)
    text = readme_table.render_all(tmp_path)
    assert text.count("Targets of issue 7 on NVIDIA H100") == 1
    assert "Targets of issue 7 on NVIDIA H100 with the `throughput` preset" in text
    # the ratio's N: Warp's best N has no JAX row, so the largest N both ran
    assert "11x at N = 1000000" in text
