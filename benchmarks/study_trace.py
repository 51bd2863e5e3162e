"""Timeline of one ``scsg study run``: when each piece of the runner ran, on which thread.

``python -m benchmarks.study_trace OUT_DIR [--label L] -- study run STUDY.toml --out S
[options]`` runs the command line in this process with the runner's pieces wrapped
(design, device start, kernel source and load, inputs and equilibrium start of each
launch, the launches, the batch writes, the final scan) and, when the command returns,
writes ``OUT_DIR/study_trace_<card or cpu>_<time>.json``: the result header and
``events``, one ``[thread, piece, start, end]`` each, in seconds from the process start
(the ``T0`` environment variable, ``date +%s.%N`` of the shell that starts the process;
else this module's import). The wrapped names are put back afterwards. The wrappers add
a few microseconds a call; the pieces a study calls thousands of times are not wrapped.
It tells where the time between the profile's phases goes (docs/performance.md 8):
which thread waits for which, what runs beside a launch. Nothing here changes what the
run computes.
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

T0 = float(os.environ.get("T0", time.time()))

#: (module, attribute) of the pieces wrapped, where the names exist in this tree
PIECES = [
    ("warp_scsg.kernels.rk4", "_wp"),
    ("warp_scsg.kernels.rk4", "_load_module"),
    ("warp_scsg.kernels.rk4", "import_kernel_source"),
    ("warp_scsg.kernels.rk4", "prepare_source"),
    ("warp_scsg.kernels.rk4", "BatchedRK4.__init__"),
    ("warp_scsg.kernels.rk4", "BatchedRK4.run"),
    ("warp_scsg.montecarlo.runner", "run_study"),
    ("warp_scsg.montecarlo.runner", "prepare"),
    ("warp_scsg.montecarlo.runner", "_store_meta"),
    ("warp_scsg.montecarlo.runner", "_finish"),
    ("warp_scsg.montecarlo.runner", "_instances_per_wave"),
    ("warp_scsg.montecarlo.store", "StudyStore.create"),
    ("warp_scsg.montecarlo.store", "StudyStore.scan"),
    ("warp_scsg.montecarlo.store", "StudyStore.put_batch"),
    ("warp_scsg.montecarlo.store", "StudyStore.write_reference"),
    ("warp_scsg.montecarlo.looks", "next_look"),
    ("warp_scsg.montecarlo.looks", "LookData.dataset"),
    ("warp_scsg.montecarlo.batches", "Batches._inputs"),
    ("warp_scsg.montecarlo.batches", "Batches._draw_ahead"),
    ("warp_scsg.montecarlo.batches", "Batches._start"),
    ("warp_scsg.montecarlo.batches", "simulate_batch"),
    ("warp_scsg.montecarlo.batches", "batch_dataset"),
    ("warp_scsg.montecarlo.batches", "Batches.close"),
    ("warp_scsg.montecarlo.preparation", "Prepared.inputs_for"),
    ("warp_scsg.simulate", "simulate"),
    ("warp_scsg.simulate", "prepare_start"),
    ("warp_scsg.simulate", "prepare_kernel"),
    ("warp_scsg.simulate", "instances_per_wave"),
]


def _wrap(
    events: list[list[Any]], module: str, attr: str, undo: list[tuple[Any, str, Any]]
) -> bool:
    """Replace ``module.attr`` (``Class.method`` allowed) by a timed call, noting in
    ``undo`` what to put back; False where this tree has no such name."""
    try:
        obj: Any = importlib.import_module(module)
        *owners, name = attr.split(".")
        for o in owners:
            obj = getattr(obj, o)
        f = getattr(obj, name)
    except (ImportError, AttributeError):
        return False

    @functools.wraps(f)
    def timed(*a: Any, **k: Any) -> Any:
        t = time.time()
        try:
            return f(*a, **k)
        finally:
            end = time.time()
            events.append(
                [threading.current_thread().name, attr, round(t - T0, 4), round(end - T0, 4)]
            )

    undo.append((obj, name, f))
    setattr(obj, name, timed)
    return True


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    label = None
    if "--label" in args:
        i = args.index("--label")
        label = args[i + 1]
        del args[i : i + 2]
    if len(args) < 3 or args[1] != "--":
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    out, command = Path(args[0]), args[2:]
    events: list[list[Any]] = []
    import warp_scsg.cli as cli

    # the kernels' pieces first (a light import), then Warp's start as the command line
    # does first, then the Monte Carlo pieces, whose imports run beside that start
    first = [p for p in PIECES if p[0] == "warp_scsg.kernels.rk4"]
    undo: list[tuple[Any, str, Any]] = []
    missing = [f"{m}:{a}" for m, a in first if not _wrap(events, m, a, undo)]
    from warp_scsg.kernels.rk4 import NO_CUDA_ENV

    study_run = command[:2] in (["study", "run"], ["study", "resume"])
    if study_run and "numpy" not in command and os.environ.get(NO_CUDA_ENV) != "1":
        cli._start_warp()  # as warp_scsg.cli.main does
    rest = [p for p in PIECES if p not in first]
    missing += [f"{m}:{a}" for m, a in rest if not _wrap(events, m, a, undo)]
    from benchmarks.environment import result_header, versions, write_result

    device = "cuda:0" if "cuda" in " ".join(command) else "cpu"
    what = "timeline of one scsg study run (thread, piece, start, end) [s]"

    try:
        return cli.main(command)
    finally:
        for obj, name, f in reversed(undo):
            setattr(obj, name, f)
        res = {
            **result_header(what, device),
            "versions": versions(["warp-lang", "numpy", "xarray"]),
            "label": label,
            "command": command,
            "not_wrapped": missing,
            "end_s": round(time.time() - T0, 4),
            "events": sorted(events, key=lambda e: e[2]),
        }
        write_result(res, out, "study_trace", res.get("card") or res["cpu"])


if __name__ == "__main__":
    sys.exit(main())
