"""The ``scsg`` command line: a thin layer over the Python API.

    scsg simulate [PARAMS.toml] --traction-speed 3 --duration 3 --dt 1e-5 --out STORE
    scsg params check FILE          validate a gearbox parameter file, run nothing
    scsg modes [PARAMS.toml] [--json]  natural frequencies and modal damping ratios
    scsg study run|resume|summary|check ...   (warp_scsg.montecarlo)
    scsg report STORE --out DIR               (warp_scsg.montecarlo)
    scsg validate --out docs/validation       (the paper comparison)

Every failure of input ends in a one-line ``scsg: error: ...`` on stderr and a non-zero
exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
from pathlib import Path

__all__ = ["main", "build_parser"]

EXIT_INPUT = 2


class CliError(Exception):
    """An error to report in one line."""


def _params(path: str | None):
    from .params import load_params

    return load_params(path)


def cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    import warp_scsg as ws

    from .results_io import check_simulation_target, write_simulation

    if args.instances < 1:
        raise CliError(f"--instances: must be >= 1, got {args.instances}")
    if args.history_instances < 0:
        raise CliError(f"--history-instances: must be >= 0, got {args.history_instances}")
    if not (args.history_dt > 0 and np.isfinite(args.history_dt)):
        raise CliError(f"--history-dt: must be a positive number of seconds, got {args.history_dt}")
    # before the run, not after it: a refused --out must not cost the simulation
    check_simulation_target(Path(args.out), args.overwrite)
    params = _params(args.params)
    if not args.quiet:
        from .devices import resolve_device
        from .montecarlo.runner import device_line

        # one line on stderr (stdout is the JSON summary); the run uses one CPU process
        print(device_line(resolve_device(args.device), cpu_workers=1), file=sys.stderr)
    n = args.instances
    inp = (ws.InstanceInputs.error_free if args.error_free else ws.InstanceInputs.nominal)(
        params, n
    )
    inp = inp.broadcast(n).replace(traction_speed=np.full(n, float(args.traction_speed)))
    every = max(1, int(round(args.history_dt / (args.dt or params.simulation.dt))))
    hist = ws.HistoryRequest(instances=tuple(range(min(n, args.history_instances))), every=every)

    def progress(done: int, total: int) -> None:
        if not args.quiet:
            print(f"\r{done}/{total} steps", end="", file=sys.stderr, flush=True)

    # the options that simulate takes under the same name, passed on as given
    same = ("duration", "dt", "window_start", "device", "precision")
    passed = {k: getattr(args, k) for k in same}
    res = ws.simulate(params, inp, history=hist, progress=progress, cpu_workers=1, **passed)
    if not args.quiet:
        print(file=sys.stderr)
    path = write_simulation(res, params, inp, Path(args.out), overwrite=args.overwrite)
    s = res.stats
    # a stage whose window held no whole mesh cycle has no load-sharing estimate (its
    # accumulators are 0, below the floor of 1 of eq. 30): null, not a number
    cycles = np.asarray(s["n_cycles"][0])

    def lsc(name: str) -> list[float | None]:
        return [
            round(float(h), 4) if c > 0 else None for h, c in zip(s[name][0], cycles, strict=True)
        ]

    summary = {
        "store": str(path),
        "device": res.meta["device"],
        "dt": res.meta["dt"],
        "steps": res.meta["n_steps"],
        "status": s["status"].tolist(),
        "H_sp (stage 3, 4)": lsc("H_sp"),
        "H_rp (stage 3, 4)": lsc("H_rp"),
        "mesh cycles (stage 3, 4)": cycles.tolist(),
        "stator_current_rms_A": round(float(s["stator_current_rms"][0]), 3),
        "torque_em_mean_Nm": round(float(s["torque_em_mean"][0]), 1),
        "drum_torque_mean_kNm": round(float(s["drum_torque_mean"][0]) / 1e3, 2),
        "rotor_speed_rpm": round(float(s["rotor_speed_mean"][0]) * 60 / 6.283185307179586, 2),
    }
    print(json.dumps(summary, indent=1))
    return 0


def cmd_params_check(args: argparse.Namespace) -> int:
    p = _params(args.file)
    from .modal import drivetrain_modes
    from .simulate import get_model, stability_limit

    # the mean system must hold every member but for the one rotation of the drivetrain
    n_rigid = len(drivetrain_modes(get_model(p)).rigid)
    if n_rigid != 1:
        raise CliError(
            f"{args.file}: the mean system has {n_rigid} rigid-body modes, not 1: "
            "a member is held by no support, coupling or mesh"
        )
    lim = stability_limit(p)
    if p.simulation.dt > lim:
        raise CliError(
            f"{args.file}: simulation.dt = {p.simulation.dt:g} s is above the stability "
            f"bound {lim:.3g} s"
        )
    print(f"{args.file}: ok (dt {p.simulation.dt:g} s, stability bound {lim:.3g} s)")
    return 0


def cmd_modes(args: argparse.Namespace) -> int:
    import math

    from .modal import drivetrain_damping, mesh_excited_modes
    from .simulate import get_model

    model = get_model(_params(args.params))
    d = drivetrain_damping(model)
    try:
        excited = {int(i) for i in mesh_excited_modes(model).indices}
        note = (
            "* reached by a mesh frequency or TVMS harmonic at 0.5-5 m/min "
            "(ISO 6336-1 main resonance band 0.85-1.15; docs/model.md, Damping)"
        )
    except ValueError as exc:  # no operating point over 0.5-5 m/min (beyond pull-out)
        excited, note = set(), f"(mesh-excited modes not marked: {exc})"
    f, z, zp = d.frequencies, d.damping_ratio, d.proportional
    rigid = {int(i) for i in d.rigid}
    if args.json:

        def num(x: float, nd: int) -> float | None:
            return None if not math.isfinite(x) else round(float(x), nd)

        out = {
            "rigid_body_modes": len(rigid),
            "modes": [
                {
                    "mode": i,
                    "frequency_hz": round(float(f[i]), 4),
                    "damping_ratio": num(z[i], 6),
                    "damping_ratio_proportional": num(zp[i], 6),
                    "damped_frequency_hz": num(d.damped_frequencies[i], 4),
                    "rigid": i in rigid,
                    "mesh_excited": i in excited,
                }
                for i in range(len(f))
            ],
        }
        print(json.dumps(out, indent=1))
        return 0
    print(f"rigid-body modes: {len(rigid)}")
    print("natural frequency [Hz] (modal damping ratio [%], damped linear system)")

    def cell(i: int) -> str:
        zz = "    -" if i in rigid or not math.isfinite(z[i]) else f"{100 * z[i]:5.2f}"
        return f"{f[i]:9.2f} ({zz}){'*' if i in excited else ' '}"

    for i in range(0, len(f), 4):
        print(" ".join(cell(j) for j in range(i, min(i + 4, len(f)))).rstrip())
    print(note)
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from .validation import write_validation

    path = write_validation(Path(args.out), quick=args.quick, device=args.device)
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="scsg", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="one operating point, histories kept")
    s.add_argument("params", nargs="?", default=None, help="gearbox TOML (default: the paper's)")
    s.add_argument("--traction-speed", type=float, default=3.0, help="[m/min]")
    s.add_argument("--duration", type=float, default=3.0, help="[s]")
    s.add_argument("--dt", type=float, default=None, help="[s] (default: the parameter file's)")
    s.add_argument("--window-start", type=float, default=None, help="[s]")
    s.add_argument("--device", default="auto", help="auto, cpu, cuda:N or numpy")
    s.add_argument("--precision", default="fp32", choices=["fp32", "fp64"])
    s.add_argument("--instances", type=int, default=1)
    s.add_argument("--history-instances", type=int, default=1)
    s.add_argument("--history-dt", type=float, default=1e-4, help="history spacing [s]")
    s.add_argument("--error-free", action="store_true", help="no STE or other error")
    s.add_argument("--out", required=True, help="output store (.zarr)")
    s.add_argument(
        "--overwrite", action="store_true", help="replace an earlier simulation store at --out"
    )
    s.add_argument("--quiet", action="store_true")
    # the store is written once the run is done: an interrupted run leaves nothing
    s.set_defaults(func=cmd_simulate, interrupted="nothing was written")

    p = sub.add_parser("params", help="gearbox parameter files")
    psub = p.add_subparsers(dest="params_command", required=True)
    pc = psub.add_parser("check", help="validate a parameter file without running")
    pc.add_argument("file")
    pc.set_defaults(func=cmd_params_check)

    m = sub.add_parser("modes", help="natural frequencies and modal damping of the drivetrain")
    m.add_argument("params", nargs="?", default=None)
    m.add_argument("--json", action="store_true", help="every mode as JSON on stdout")
    m.set_defaults(func=cmd_modes)

    v = sub.add_parser("validate", help="regenerate docs/validation.md against the paper")
    v.add_argument("--out", default="docs/validation")
    v.add_argument("--quick", action="store_true", help="short runs (as in the test suite)")
    v.add_argument("--device", default="auto")
    v.set_defaults(func=cmd_validate, interrupted="the page was not rewritten")

    # study and report (the Monte Carlo layer ships in the same distribution: an import
    # error there is a bug to see, not a reason to drop the commands)
    from .montecarlo import cli as mc_cli

    mc_cli.register(sub)
    return ap


def _start_warp() -> None:
    """Import and initialise Warp (its CUDA driver included) on a daemon thread, beside
    the imports of the Monte Carlo package that a study command pays first: the driver's
    start runs in native code, outside the interpreter lock."""
    import threading

    from .kernels.rk4 import _wp

    def work() -> None:
        try:
            _wp()
        except Exception:  # noqa: BLE001 - the command's own device query reports it
            pass

    threading.Thread(target=work, name="scsg-warp", daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    from .inputs import InputError
    from .kernels.rk4 import NO_CUDA_ENV, DeviceUnavailableError
    from .modal import StepTooLargeError
    from .params import ParameterError

    words = sys.argv[1:] if argv is None else list(argv)
    study_run = words[:2] in (["study", "run"], ["study", "resume"])
    # without CUDA, Warp's quiet start redirects stderr for a moment: not on a thread
    if study_run and "numpy" not in words and os.environ.get(NO_CUDA_ENV) != "1":
        _start_warp()
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its one-line usage error
        return int(exc.code or 0)
    try:
        return int(args.func(args) or 0)
    except (
        CliError,
        ParameterError,
        InputError,
        StepTooLargeError,
        DeviceUnavailableError,
        ValueError,
        OSError,
    ) as exc:
        print(f"scsg: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        note = getattr(args, "interrupted", None)
        print(f"scsg: error: interrupted{'; ' + note if note else ''}", file=sys.stderr)
        return 130
    finally:
        # the process ends next: its last collection would walk every object the
        # command made (Warp's parse of a kernel alone is millions), a second or more;
        # frozen, the exit skips that walk (atexit handlers and flushes still run)
        if argv is None:
            gc.freeze()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
