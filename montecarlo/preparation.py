"""A study prepared to run: its parameters validated and its design drawn.

:func:`prepare` validates a study against its parameter file and draws every
instance's inputs (:mod:`.sampling`, :mod:`.mapping`); :class:`Prepared` gives the
inputs of any instance, so which batch computes an instance does not change its
result. :func:`load_prepared` rebuilds a stored study's design and checks it is the
one the store started with.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from warp_scsg.devices import host_map, host_threads

from .mapping import MappingPlan, build_plan
from .sampling import Design, build_design, design_layout, fresh_entropy
from .store import StoreError, StudyStore
from .study import Study, StudyError, loads_study, one_line

__all__ = ["Prepared", "prepare", "load_prepared", "load_params", "model_fingerprint"]

#: instances a host thread draws at once (:meth:`Prepared.inputs_for`), and the threads
#: at most: below a block, one call on the caller's thread
INPUT_BLOCK = 512
INPUT_THREADS = 8


@dataclass(frozen=True)
class Prepared:
    """Everything needed to compute any instance of a study."""

    study: Study
    params: Any  #: warp_scsg.GearboxParams
    params_text: str
    plan: MappingPlan  #: the first design's (factors and groups are every design's)
    design: Design
    points: tuple[tuple[float, float | None], ...]
    #: the mapping of each design of the grid (:meth:`SweepSpec.designs`), and the
    #: design of each sweep point; one design when the study sweeps none
    plans: tuple[MappingPlan, ...] = ()
    point_plan: tuple[int, ...] = ()

    @property
    def history_instances(self) -> tuple[int, ...]:
        """Global indices of the instances whose histories the study keeps."""
        h = self.study.simulation.history
        return () if h is None else h.resolve(self.design.n_per_point, self.design.n_points)

    def design_coords(self, instances: np.ndarray) -> dict[str, np.ndarray]:
        """The swept design axes' values of each instance (axis -> (n,)); {} when the
        study sweeps none."""
        sweep = self.study.sweep
        if not sweep.design_axes:
            return {}
        designs = sweep.point_designs()
        pts = self.design.point_of(np.asarray(instances, dtype=np.int64))
        return {
            axis: np.array([designs[p][axis] for p in pts], dtype=np.float64)
            for axis in sweep.design_axes
        }

    def inputs_for(self, instances: np.ndarray) -> dict[str, np.ndarray]:
        """Input arrays (leading axis len(instances)) of global instance indices.

        An instance's inputs are a function of its row alone, so a long list is drawn in
        blocks of :data:`INPUT_BLOCK` on a few host threads (the inverse CDFs and the
        pitch sums release the GIL) and joined in order: the same arrays, bit for bit
        (``tests/test_montecarlo_sampling.py``)."""
        inst = np.asarray(instances, dtype=np.int64)
        threads = host_threads(-(-inst.size // INPUT_BLOCK), INPUT_THREADS)
        if threads <= 1:
            return self._inputs_of(inst)
        blocks = [inst[a : a + INPUT_BLOCK] for a in range(0, inst.size, INPUT_BLOCK)]
        parts = host_map(self._inputs_of, blocks, threads, "scsg-draw")
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _inputs_of(self, inst: np.ndarray) -> dict[str, np.ndarray]:
        U = self.design.rows(inst)
        pts = self.design.point_of(inst)
        ts = np.array([self.points[p][0] for p in pts], dtype=np.float64)
        hb_list = [self.points[p][1] for p in pts]
        hb = None if any(h is None for h in hb_list) else np.array(hb_list, dtype=np.float64)
        if len(self.plans) <= 1:
            return self.plan.transform(U, ts, hb)
        # each design's mapping on its instances' rows: the same rows (common random
        # numbers) scaled by each design's tolerances
        which = np.array([self.point_plan[p] for p in pts], dtype=np.int64)
        out: dict[str, np.ndarray] | None = None
        for k in np.unique(which):
            sel = np.flatnonzero(which == k)
            part = self.plans[k].transform(U[sel], ts[sel], None if hb is None else hb[sel])
            if out is None:
                out = {key: np.empty((inst.size,) + v.shape[1:]) for key, v in part.items()}
            for key, v in part.items():
                out[key][sel] = v
        assert out is not None
        return out


def model_fingerprint() -> str:
    """sha256 (first 16 hex digits) of the model's source (warp_scsg and its kernels).

    Recorded in the store and in every batch, so a resume after the model code
    changed says so (results of later batches may differ from earlier ones).
    """
    from warp_scsg.simulate import source_fingerprint

    return source_fingerprint()


def _params_text(study: Study) -> str:
    from warp_scsg.params import default_params_text

    p = study.params_path()
    if p is None:
        return default_params_text()
    try:
        return p.read_text()
    except OSError as exc:
        raise StudyError(one_line(f"study.params: cannot read {p}: {exc.strerror}")) from None
    except UnicodeDecodeError:
        raise StudyError(f"study.params: {p} is not a UTF-8 text file") from None


def load_params(text: str, where: str = "study.params") -> Any:
    import warp_scsg

    try:
        return warp_scsg.loads_params(text)
    except warp_scsg.ParameterError as exc:
        raise StudyError(one_line(f"{where}: {exc}")) from None


def prepare(study: Study, params_text: str | None = None, entropy: int | None = None) -> Prepared:
    """Validate a study against its parameter file and draw its design.

    ``params_text`` defaults to the study's parameter file; ``entropy`` to the
    study's seed (a fresh one when it has none). Raises :class:`StudyError`.
    """
    text = _params_text(study) if params_text is None else params_text
    params = load_params(text)
    if entropy is None:
        entropy = study.seed if study.seed is not None else fresh_entropy()
    plans = _checked_plans(study, params)
    plan = plans[0]
    design = build_design(study, plan, entropy)
    n_op = len(study.sweep.operating_points())
    point_plan = tuple(p // n_op for p in range(study.sweep.n_points))
    return Prepared(
        study, params, text, plan, design, tuple(study.sweep.points()), tuple(plans), point_plan
    )


def _checked_plans(study: Study, params: Any) -> list[MappingPlan]:
    """The study checked against its parameter file, and the mapping of each design of
    its grid (one when it sweeps none), every design drawing the same inputs."""
    _check_against_params(study, params)
    plan = build_plan(study, params)
    designs = study.sweep.designs()
    if len(designs) <= 1:
        return [plan]
    assert study.tolerances is not None  # the study's check asks for it
    plans = [
        build_plan(dataclasses.replace(study, tolerances=study.tolerances.with_design(d)), params)
        for d in designs
    ]
    names = [f.name for f in plans[0].factors]
    for d, p in zip(designs, plans, strict=True):
        if [f.name for f in p.factors] != names:  # pragma: no cover - guards the mapping
            raise StudyError(f"sweep: the design {d} draws other inputs than the first")
    return plans


def check_study(study: Study) -> tuple[MappingPlan, int, int]:
    """Every check :func:`prepare` makes, without drawing the design (which for a large
    Saltelli study is most of the time): the first design's mapping, the instances per
    sweep point and the sweep points. Raises :class:`StudyError`."""
    plan = _checked_plans(study, load_params(_params_text(study)))[0]
    n_pp, n_points = design_layout(study, plan)
    return plan, n_pp, n_points


def _check_against_params(study: Study, params: Any) -> None:
    from warp_scsg.simulate import stability_limit

    sim = study.simulation
    dt = params.simulation.dt if sim.dt is None else sim.dt
    if sim.dt is None and dt >= sim.duration:
        raise StudyError(
            f"simulation.duration: {sim.duration:g} s is not longer than the default step {dt:g} s"
        )
    if sim.window_start is None:
        ws = min(params.simulation.transient, 0.5 * sim.duration)
        if ws >= sim.duration:  # pragma: no cover - min() above prevents it
            raise StudyError("simulation.window_start: the window would be empty")
    # stiffness scatter raises the highest natural frequency: check the worst case
    scale_max = 1.0
    for v in study.vary:
        if v.quantity in ("mesh_stiffness_scale", "bearing_stiffness_scale"):
            scale_max = max(scale_max, v.dist.support()[1])
    limit = stability_limit(params) / math.sqrt(scale_max)
    if dt > limit:
        raise StudyError(
            f"simulation.dt: {dt:.3g} s is above the RK4 stability bound {limit:.3g} s of the "
            "highest natural frequency (with the stiffest drawn scale); use a smaller dt"
        )


def load_prepared(store: StudyStore) -> Prepared:
    """Rebuild a stored study's design and check it matches the one it started with."""
    meta = store.meta
    try:
        study = loads_study(meta["study_toml"])
        entropy = int(meta["seed_entropy"])
        params_text = meta["params_toml"]
    except (KeyError, ValueError, TypeError) as exc:
        raise StoreError(f"{store.path}: store.json lacks a valid study record ({exc})") from None
    except StudyError as exc:
        raise StoreError(f"{store.path}: the stored study no longer validates: {exc}") from None
    prep = prepare(study, params_text=params_text, entropy=entropy)
    if prep.design.digest() != meta.get("design_digest"):
        raise StoreError(
            f"{store.path}: the instances drawn now differ from those the store was started "
            "with (another numpy/scipy/SALib version?); finish it with the versions in "
            "store.json or start a new store"
        )
    if prep.design.n_instances != int(meta.get("n_instances", -1)):
        raise StoreError(
            f"{store.path}: instance count differs from store.json"
        )  # pragma: no cover
    return prep
