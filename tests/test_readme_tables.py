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


def test_a_settled_run_is_the_cards_table_run(tmp_path):
    """Of one card's runs, one timed over settled windows is shown before a newer one
    timed without them, and the table says which kind of window it shows."""
    from benchmarks import readme_table

    def run(name, date, window):
        r = {
            "kind": "gpu",
            "environment": {"date": date, "nvidia_smi": {"name": "NVIDIA H100 80GB HBM3"}},
            "summary": {"speedup_vs_jax_at_best": 1.0},
            "model": {
                "dt": 2e-5,
                **({"window_steps": 3371, "window_simulated_s": 0.06742} if window else {}),
            },
        }
        (tmp_path / name).write_text(json.dumps(r))

    run("throughput_a_2026-12-16T0900.json", "2026-12-16T09:00", window=True)
    run("throughput_a_2026-12-16T1000.json", "2026-12-16T10:00", window=False)
    (picked,) = readme_table.latest_gpu_per_card(tmp_path)
    assert picked[0].name.endswith("T0900.json")
    assert "at least 3371 steps" in readme_table.render(picked, None)
    run("throughput_a_2026-12-16T1100.json", "2026-12-16T11:00", window=True)
    (picked,) = readme_table.latest_gpu_per_card(tmp_path)
    assert picked[0].name.endswith("T1100.json")
    only_short = (
        tmp_path / "x.json",
        json.loads((tmp_path / "throughput_a_2026-12-16T1000.json").read_text()),
    )
    assert "biased up" in readme_table.render(only_short, None)
