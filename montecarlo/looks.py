"""A sequential study's looks: batches only for the cells still undecided.

A study with ``[statistics] max_instances_per_point`` runs look after look
(``StatisticsSpec.look_sizes``): each look fills every undecided cell to its next
planned size, and the decisions are re-derived before every look (:mod:`.statistics`)
from every batch the store holds: the statistics of the batches this run computed are
kept in memory (:class:`LookData`), those it found in the store (a resume) or a Dask
worker wrote are read from it once, so a resume continues where the study stopped and
the next look's launch runs while the writer still writes the last one's batches.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from typing import Any

from .batches import (
    MAX_GPU_BATCH,
    Batches,
    Computed,
    Progress,
    Reference,
    Writer,
    auto_batch_size,
    rows_of,
    split_ranges,
)
from .preparation import Prepared
from .profile import StudyProfile
from .store import BatchInfo, StudyStore, batch_dataset, batch_name

__all__ = [
    "look_ranges",
    "next_look",
    "launches",
    "part_wave_first",
    "budget_spent",
    "execute_sequential",
    "LookData",
]


#: the inputs a decision reads of a launch (batch_dataset's sweep coordinates)
_SWEEP_INPUTS = ("traction_speed", "coal_hardness")


class LookData:
    """The statistics a sequential study decides on, per batch (instance range): in
    memory for the launches this run computed (:meth:`add`, given as
    ``Batches.on_computed``), read from the store for the batches that were there before
    (``finished``) or that a Dask worker committed (:meth:`recorded`). A range computed
    again (a failed launch's half) replaces what overlaps it."""

    def __init__(self, prep: Prepared, store: StudyStore, finished: Sequence[BatchInfo]):
        self.prep = prep
        self.store = store
        #: (start, stop) -> the range's Dataset (statistics, sweep point, coordinates);
        #: None while it is only in the store; (launch, slice) while it is a slice of a
        #: launch computed here, made a Dataset when a decision first reads it
        self._parts: dict[tuple[int, int], Any] = {(b.start, b.stop): None for b in finished}

    def spans(self) -> list[tuple[int, int]]:
        """The instance ranges held, sorted."""
        return sorted(self._parts)

    def _put(self, span: tuple[int, int], ds: Any) -> None:
        a, b = span
        for old in [s for s in self._parts if s[0] < b and a < s[1] and s != span]:
            del self._parts[old]
        self._parts[span] = ds

    def add(self, c: Computed) -> None:
        """The ranges of a launch computed here, with their statistics (kept as slices of
        the launch: the last look of a study, after which nothing is decided, builds no
        Dataset of them). Of the inputs only the sweep values are kept."""
        c = dataclasses.replace(c, inputs={k: c.inputs[k] for k in _SWEEP_INPUTS})
        pos = 0
        for a, b in c.ranges:
            self._put((a, b), (c, slice(pos, pos + (b - a))))
            pos += b - a

    def _computed(self, c: Computed, sl: slice) -> Any:
        """The Dataset a decision reads of slice ``sl`` of launch ``c``."""
        prep = self.prep
        part = c.instances[sl]
        where = {k: rows_of(c.inputs[k], sl, c.instances.size) for k in _SWEEP_INPUTS}
        ds = batch_dataset(
            part,
            {k: v[sl] for k, v in c.stats.items()},
            where,
            prep.design.point_of(part),
            prep.design.sample_of(part),
            design=prep.design_coords(part),
        )
        return _outputs(ds)

    def recorded(self, info: BatchInfo) -> None:
        """A batch committed to the store by someone else (a Dask worker)."""
        if (info.start, info.stop) not in self._parts:
            self._put((info.start, info.stop), None)

    def dataset(self) -> Any:
        """Every range held as one Dataset along ``instance`` (sorted), as
        ``StudyStore.open_results`` gives the decision's variables."""
        import xarray as xr

        from .store_files import DATA, open_zarr

        for span, ds in list(self._parts.items()):
            if ds is None:
                got = open_zarr(self.store.path / "batches" / batch_name(*span) / DATA)
                self._parts[span] = _outputs(got)
            elif isinstance(ds, tuple):
                self._parts[span] = self._computed(*ds)
        parts = [self._parts[s] for s in self.spans()]
        if len(parts) == 1:
            return parts[0]
        ds = xr.concat(
            parts, dim="instance", data_vars="all", coords="different", compat="equals",
            join="exact",
        )  # fmt: skip
        return ds.sortby("instance")


def _outputs(ds: Any) -> Any:
    """A batch's Dataset without its inputs (``in_`` variables) and the coordinates only
    they used: what a decision reads, alike for a batch computed here and one read."""
    ds = ds.drop_vars([v for v in ds.data_vars if v.startswith("in_")])
    used = {d for v in ds.data_vars.values() for d in v.dims}
    return ds.drop_vars([c for c, v in ds.coords.items() if not set(v.dims) <= used])


def look_ranges(prep: Prepared, held: Sequence[tuple[int, int]]) -> list[tuple[int, int]] | None:
    """The instance ranges a sequential study's cells miss below their current look.

    ``held``: the (start, stop) ranges of the batches done. Each cell's target is the
    smallest planned look size (``StatisticsSpec.look_sizes``) at or above the highest
    instance it holds; the ranges fill the cell to it (gaps left by a lost batch
    included). None when every cell stands at a look size: the decisions are then taken
    (:func:`next_look`)."""
    st = prep.study
    n_pp = prep.design.n_per_point
    sizes = st.statistics.look_sizes(st.instances_per_point)
    out: list[tuple[int, int]] = []
    for p in range(prep.design.n_points):
        lo = p * n_pp
        mine = sorted((max(a, lo), min(b, lo + n_pp)) for a, b in held)
        mine = [(a, b) for a, b in mine if a < b]
        extent = max((b for _a, b in mine), default=lo) - lo
        target = next(t for t in sizes if t >= max(extent, 1))
        pos = lo
        for a, b in mine:
            if a > pos:
                out.append((pos, min(a, lo + target)))
            pos = max(pos, b)
        if pos < lo + target:
            out.append((pos, lo + target))
    out = [(a, b) for a, b in out if a < b]
    return out or None


def budget_spent(prep: Prepared, held: Sequence[tuple[int, int]]) -> bool:
    """Whether every cell of a sequential study holds its budget (the last planned look
    size, ``StatisticsSpec.look_sizes``) among ``held``, the disjoint (start, stop)
    ranges of the batches done: then no look can follow, whatever the decisions."""
    st = prep.study
    n_pp = prep.design.n_per_point
    budget = st.statistics.look_sizes(st.instances_per_point)[-1]
    for p in range(prep.design.n_points):
        lo, hi = p * n_pp, p * n_pp + budget
        if sum(max(0, min(b, hi) - max(a, lo)) for a, b in held) < budget:
            return False
    return True


def next_look(prep: Prepared, ds: Any) -> list[tuple[int, int]]:
    """The ranges of a sequential study's next look, decided on ``ds`` (every instance
    held: ``StudyStore.open_results`` or :meth:`LookData.dataset`): the next planned
    size of every cell still undecided at the study's limit, whose design has not failed
    and that is below the budget (``statistics.cells_to_extend``). Empty when the study
    is decided or the budget is spent."""
    from . import statistics as stats_mod

    st = prep.study
    limits = dict(st.statistics.limits)
    points = stats_mod.sequential_points(ds, st, limits)
    decision = stats_mod.decision_settings(st, limits)
    todo = stats_mod.cells_to_extend(
        points, decision, st.statistics.target_exceedance, st.sweep.design_axes
    )
    n_pp = prep.design.n_per_point
    sizes = st.statistics.look_sizes(st.instances_per_point)
    have = {int(pt["sweep_point"]): int(pt["n"]) for pt in points}
    out = []
    for p in todo:
        n = have.get(p, 0)
        nxt = next((t for t in sizes if t > n), None)
        if nxt is not None:
            out.append((p * n_pp + n, p * n_pp + nxt))
    return out


def launches(ranges: list[tuple[int, int]], size: int) -> list[list[tuple[int, int]]]:
    """Ranges packed into launches of at most ``size`` instances (a range longer than
    that is split)."""
    parts = split_ranges(ranges, max(size, 1))
    out: list[list[tuple[int, int]]] = []
    cur: list[tuple[int, int]] = []
    n = 0
    for a, b in parts:
        if cur and n + (b - a) > size:
            out.append(cur)
            cur, n = [], 0
        cur.append((a, b))
        n += b - a
    if cur:
        out.append(cur)
    return out


def part_wave_first(
    todo: list[list[tuple[int, int]]], wave: int | None
) -> list[list[tuple[int, int]]]:
    """The launches ``todo`` with each one's part-wave run first, as a launch of its own.

    A device that runs ``wave`` instances at once runs a launch of n > ``wave`` in
    ceil(n / wave) waves, the last holding n mod ``wave``; nearly as long as a full one.
    As a launch of its own ahead of the full waves (its trailing ranges, whole, at least
    that many instances) it takes the same device time, but the full waves' inputs are
    drawn while it runs and its writes go on while they run. Unchanged without a
    ``wave`` or where no range boundary leaves a shorter launch."""
    if not wave:
        return todo
    out: list[list[tuple[int, int]]] = []
    for group in todo:
        n = sum(b - a for a, b in group)
        rest = n % wave
        if n <= wave or rest == 0:
            out.append(group)
            continue
        k, tail = len(group), 0
        while k > 0 and tail < rest:
            k -= 1
            tail += group[k][1] - group[k][0]
        out.extend([group[k:], group[:k]] if k > 0 else [group])
    return out


def execute_sequential(
    prep: Prepared,
    store: StudyStore,
    finished: list[BatchInfo],
    *,
    device: str,
    precision: str,
    batch_size: int,
    cpu_workers: int | None,
    progress: bool,
    max_batches: int | None,
    ref_pending: bool,
    log: list[str],
    profile: StudyProfile,
    client: Any = None,
    wave: Callable[[], int | None] | None = None,
) -> tuple[int, int, bool]:
    """A sequential study (``[statistics] max_instances_per_point``): look after look,
    batches only for the cells still undecided, until every cell is decided (or its
    design has failed) or holds the budget. The decisions are re-derived before every
    look from every batch held (:class:`LookData`), so a resume continues where the
    study stopped. ``wave`` gives the CUDA device's instances a wave
    (``warp_scsg.simulate.instances_per_wave``): a look sized to the device then runs
    its part-wave first (:func:`part_wave_first`). Returns (instances computed, batches
    computed, whether the stopping rule is met)."""
    st = prep.study
    workers = cpu_workers if cpu_workers is not None else (os.cpu_count() or 1)
    done = sum(b.size for b in finished)
    first = st.instances_per_point * prep.design.n_points
    bar = Progress(max(first, done), done, progress, st.name)
    counts = {"computed": 0, "batches": 0}
    data = LookData(prep, store, finished)
    run = Batches(prep, store, device, precision, cpu_workers, bar, profile, log)
    run.on_computed = data.add

    def count(info: BatchInfo) -> None:
        counts["computed"] += info.size
        counts["batches"] += 1
        data.recorded(info)
        bar.postfix(batch=info.size)

    ref = None
    if ref_pending:
        if device == "numpy" or client is not None:
            if client is None:
                run.reference_with_retry()
        else:
            ref = Reference.of(prep)
    writer = Writer(profile, lambda infos: [count(i) for i in infos], store)
    started = 0
    met = False
    try:
        while True:
            held = data.spans()
            ranges = look_ranges(prep, held)
            if ranges is None:
                if budget_spent(prep, held):
                    # no cell can grow: the stopping rule holds whatever the decisions
                    # (which the summary and the report take from the store)
                    met = True
                    break
                with profile.phase("decide"):
                    ranges = next_look(prep, data.dataset())
                if not ranges:
                    met = True
                    break
            n_look = sum(b - a for a, b in ranges)
            if bar.bar is not None:
                bar.bar.total = int(bar.pos + n_look)
                bar.bar.refresh()
            if client is not None:
                from . import distributed as dd

                size = batch_size if batch_size > 0 else MAX_GPU_BATCH
                parts = split_ranges(ranges, size)
                if max_batches is not None:
                    parts = parts[: max(max_batches - started, 0)]
                    if not parts:
                        break
                dd.execute(
                    prep,
                    store,
                    client,
                    parts,
                    device=device,
                    precision=precision,
                    history=prep.history_instances,
                    reference=ref_pending and not store.has_reference(),
                    bar=bar,
                    on_batch=count,
                    log=log,
                )
                started += len(parts)
                continue
            size = batch_size if batch_size > 0 else auto_batch_size(device, n_look, workers)
            if not device.startswith("cuda") and batch_size <= 0:
                size = n_look  # one launch a look: the CPU path spreads it over its cores
            todo = launches(ranges, size)
            if batch_size <= 0 and wave is not None:
                # estimated without the kernel, which loads on a helper thread meanwhile
                todo = part_wave_first(todo, wave())
            for k, launch in enumerate(todo):
                if max_batches is not None and started >= max_batches:
                    return counts["computed"], counts["batches"], False
                ahead = todo[k + 1] if k + 1 < len(todo) else None
                run.launch(launch, writer, count, reference=ref, ahead=ahead)
                ref = None
                started += 1
    finally:
        run.close(writer)
    return counts["computed"], counts["batches"], met
