"""Shard a CPU run over processes: Warp's CPU kernels run on one thread each."""

from __future__ import annotations

import multiprocessing as mp
import warnings
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Any

import numpy as np

from .inputs import InstanceInputs
from .params import GearboxParams, loads_params


def _worker(text: str, inputs: dict, kwargs: dict) -> dict:
    from .simulate import simulate

    params = loads_params(text)
    res = simulate(params, InstanceInputs.from_dict(inputs), device="cpu", cpu_workers=1, **kwargs)
    return {"stats": res.stats, "meta": res.meta, "final": res.final_state}


if TYPE_CHECKING:
    from .simulate import SimulationResult


def run_sharded(
    params: GearboxParams,
    inputs: InstanceInputs,
    workers: int,
    *,
    progress: Callable[[int, int], None] | None,
    meta: dict,
    **kwargs: Any,
) -> SimulationResult:
    """Split the instances into ``workers`` contiguous shards, one process each."""
    from .simulate import SimulationResult

    n = inputs.n
    workers = min(workers, n)
    bounds = np.linspace(0, n, workers + 1).astype(int)
    text = params.source_text
    if not text:
        raise ValueError("sharded CPU runs need parameters loaded from TOML text")
    ctx = mp.get_context("spawn")
    parts: list[dict | None] = [None] * workers
    n_steps = meta["n_steps"]
    done = 0
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
            futs = {
                ex.submit(
                    _worker, text, inputs.take(slice(bounds[k], bounds[k + 1])).to_dict(), kwargs
                ): k
                for k in range(workers)
            }
            for fut in futs:
                k = futs[fut]
                parts[k] = fut.result()
                done += 1
                if progress is not None:
                    progress(int(n_steps * done / workers), n_steps)
    except BrokenProcessPool:
        # a spawned worker could not start (typically: the caller's script has no
        # ``if __name__ == "__main__":`` guard, or runs from stdin); run in this process
        warnings.warn(
            "worker processes could not start; running on one core "
            "(guard the calling script with if __name__ == '__main__')",
            RuntimeWarning,
            stacklevel=3,
        )
        parts = [_worker(text, inputs.to_dict(), kwargs)]
        workers = 1
    stats = {key: np.concatenate([p["stats"][key] for p in parts]) for key in parts[0]["stats"]}
    meta = dict(meta)
    meta["cpu_workers"] = workers
    meta["run_seconds"] = max(p["meta"].get("run_seconds", 0.0) for p in parts)
    meta["compile_seconds"] = max(p["meta"].get("compile_seconds", 0.0) for p in parts)
    final = np.concatenate([p["final"] for p in parts])
    return SimulationResult(stats, None, None, meta, final)
