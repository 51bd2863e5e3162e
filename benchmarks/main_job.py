"""Time the README's main job (the embedded default study, then its report) here.

    python -m benchmarks.main_job [--out benchmarks/results] [--keep-cache]

Runs ``scsg study run --out STORE`` and ``scsg report STORE --out DIR`` in a fresh
temporary folder, with a fresh Warp kernel cache unless ``--keep-cache`` (so the
first-use compile is included, as on a fresh machine), and records the wall time of
each, the runner's own line and the machine in ``main_job_<cpu>_<date>.json``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _timed(cmd: list[str], env: dict[str, str], cwd: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    out = {"command": " ".join(cmd[2:]), "returncode": r.returncode, "wall_s": wall}
    lines = (r.stdout + r.stderr).strip().splitlines()
    done = [x for x in lines if "instances done" in x or "report written" in x]
    out["result_line"] = done[-1] if done else (lines[-1] if lines else "")
    return out


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results", help="folder of the JSON ('' none)")
    ap.add_argument("--keep-cache", action="store_true", help="use the current kernel cache")
    a = ap.parse_args(argv)
    from benchmarks.cpu_peers import dist_versions, slug

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        env = dict(os.environ)
        if not a.keep_cache:
            env["WARP_SCSG_KERNEL_CACHE"] = str(work / "kernel-cache")
        scsg = [sys.executable, "-m", "warp_scsg.cli"]
        run = _timed([*scsg, "study", "run", "--out", "study", "--no-progress"], env, work)
        rep = _timed([*scsg, "report", "study", "--out", "report"], env, work)
    res: dict[str, Any] = {
        "what": "the README's main job: scsg study run (embedded default study) + scsg report",
        "date": _dt.datetime.now(_dt.UTC).isoformat(),
        "cpu": _cpu_name(),
        "cores": os.cpu_count(),
        "fresh_kernel_cache": not a.keep_cache,
        "versions": {
            "python": platform.python_version(),
            **dist_versions(("warp-lang", "numpy", "xarray", "zarr", "matplotlib", "warp-scsg")),
        },
        "study_run": run,
        "report": rep,
    }
    print(json.dumps(res, indent=1))
    if a.out:
        stamp = res["date"][:10]
        path = Path(a.out) / f"main_job_{slug(res['cpu'])}_{stamp}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(res, indent=1) + "\n")
        print("wrote", path)
    return 0 if run["returncode"] == 0 and rep["returncode"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
