"""The result store of a study: Zarr batches that are atomic, checksummed, resumable.

Layout of a store directory ``STORE``::

    STORE/store.json        what the study is (version, study and parameter TOML,
                            seed entropy, versions, design digest, sizes)
    STORE/manifest.json     finished batches: range and sha256 digest of each
    STORE/lock              held with flock(2) by the one process writing; holds
                            its host, pid and start time
    STORE/batches/b<start>-<stop>/
        data.zarr.zip       xarray Dataset of instances [start, stop) (a Zarr store
                            in one zip file: one file to hash and sync)
        history.zarr.zip    decimated histories of kept instances (optional)
        SHA256SUMS          sha256 of every file of the batch
    STORE/reference/        the same for the reference runs (tolerance-free and
                            paper-nominal gearbox at each sweep point)
    STORE/tmp/              batches being written

A batch is written into ``tmp/``, its files are hashed into ``SHA256SUMS`` and
synced, and the directory is renamed into ``batches/`` in one ``rename(2)``:
a batch is either wholly there or absent. The manifest is then replaced
atomically. On resume every batch is re-hashed: a batch whose files do not
match its checksums (truncated, corrupted) is removed and recomputed; a
complete batch missing from the manifest (killed between rename and manifest
update) is adopted.

Two writers are refused: the lock is an ``flock`` on ``STORE/lock``, which
the kernel releases when its holder dies (also under ``kill -9``), so a
stale lock is recognised by simply being free. A lock left by a process on
another host is refused unless ``break_lock`` is given (``flock`` is not
reliable across network file systems).

Variables of ``data.zarr.zip`` (docs/contracts.md, "Store"): one per ``stats``
key of ``warp_scsg.simulate`` (same names), one per input prefixed ``in_``,
``sweep_point`` and ``sample`` (int), with coordinates ``instance`` (global
index), ``traction_speed`` [m/min] and ``coal_hardness`` [-] along
``instance``, and ``mesh``, ``member``, ``stage``, ``planet``, ``harmonic``
labels.

The files' primitives, format constants and errors are :mod:`.store_files`, the lock
:mod:`.store_lock`, the datasets :mod:`.store_datasets`; this module re-exports what
it exported before them.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import uuid
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .store_datasets import batch_dataset, dims_for, history_dataset, label_coords
from .store_files import (
    DATA,
    HISTORY,
    READABLE_VERSIONS,
    STORE_FORMAT,
    STORE_VERSION,
    StoreError,
    StoreLockedError,
    StoreVersionError,
    file_sha256,
    fsync_dir,
    now,
    open_zarr,
    read_json,
    sums_text,
    sync_tree,
    to_zarr,
    tree_files,
    write_json_atomic,
)
from .store_lock import StoreLock

__all__ = [
    "STORE_VERSION",
    "READABLE_VERSIONS",
    "StoreError",
    "StoreLockedError",
    "StoreVersionError",
    "BatchInfo",
    "StoreLock",
    "StudyStore",
    "dims_for",
    "batch_dataset",
    "history_dataset",
    "open_results",
    "open_reference",
    "open_histories",
]


#: the coordinate labels and the checksum list under the names other modules import
_label_coords = label_coords
_sums_text = sums_text

_BATCH_RE = re.compile(r"^b(\d{9,})-(\d{9,})$")
#: threads that verify a store's batches side by side, at most
VERIFY_THREADS = 8


def batch_name(start: int, stop: int) -> str:
    """Directory name of the batch of instances [start, stop)."""
    return f"b{start:09d}-{stop:09d}"


# --------------------------------------------------------------------- store
@dataclass(frozen=True)
class BatchInfo:
    """A finished batch: instances [start, stop), digest, instances not ok."""

    start: int
    stop: int
    sha256: str
    n_failed: int = 0

    @property
    def name(self) -> str:
        """Directory name."""
        return batch_name(self.start, self.stop)

    @property
    def size(self) -> int:
        """Number of instances."""
        return self.stop - self.start


class StudyStore:
    """A study's result store on disk (see the module docstring)."""

    def __init__(self, path: str | Path, meta: dict[str, Any]):
        self.path = Path(path)
        self.meta = meta
        self.log: list[str] = []

    # ------------------------------------------------------------- create
    @staticmethod
    def is_store(path: str | Path) -> bool:
        """Whether ``path`` holds a store (has ``store.json``)."""
        return (Path(path) / "store.json").is_file()

    @classmethod
    def create(cls, path: str | Path, meta: Mapping[str, Any]) -> StudyStore:
        """Write ``store.json`` of a new store (the caller holds the lock)."""
        p = Path(path)
        full = {"format": STORE_FORMAT, "store_version": STORE_VERSION, "created": now(), **meta}
        for sub in ("batches", "tmp", "reference"):
            (p / sub).mkdir(parents=True, exist_ok=True)
        write_json_atomic(p / "store.json", full)
        write_json_atomic(p / "manifest.json", {"store_version": STORE_VERSION, "batches": {}})
        return cls(p, full)

    @classmethod
    def open(cls, path: str | Path) -> StudyStore:
        """Open an existing store, refusing unknown formats and versions."""
        p = Path(path)
        if not p.exists():
            raise StoreError(f"{p}: no such store")
        if not p.is_dir():
            raise StoreError(f"{p}: not a directory, so not a study store")
        sj = p / "store.json"
        if not sj.is_file():
            raise StoreError(f"{p}: not a warp-scsg study store (no store.json)")
        meta = read_json(sj, "store.json")
        if not isinstance(meta, dict) or meta.get("format") != STORE_FORMAT:
            raise StoreError(f"{p}: store.json is not a warp-scsg study store description")
        ver = meta.get("store_version")
        if isinstance(ver, bool) or not isinstance(ver, int):
            raise StoreVersionError(f"{p}: store.json has no valid store_version ({ver!r})")
        if ver not in READABLE_VERSIONS:
            newer = ver > STORE_VERSION
            raise StoreVersionError(
                f"{p}: store version {ver} (written by warp-scsg "
                f"{meta.get('package_version', '?')}) is "
                + ("newer than" if newer else "not one of")
                + f" the versions this package reads ({', '.join(map(str, READABLE_VERSIONS))})"
                + ("; upgrade warp-scsg to read it" if newer else "")
            )
        for sub in ("batches", "tmp", "reference"):
            (p / sub).mkdir(exist_ok=True)
        return cls(p, meta)

    def lock(self, break_lock: bool = False) -> StoreLock:
        """A :class:`StoreLock` for this store (use ``with``)."""
        return StoreLock(self.path, break_lock=break_lock)

    # ----------------------------------------------------------- manifest
    def _manifest(self) -> dict[str, Any]:
        mp = self.path / "manifest.json"
        try:
            m = read_json(mp, "manifest.json")
        except FileNotFoundError:
            return {}
        except StoreError as exc:
            self.log.append(f"{exc}; rebuilding it from the batches")
            return {}
        if not isinstance(m, dict) or not isinstance(m.get("batches"), dict):
            self.log.append("manifest.json malformed; rebuilding it from the batches")
            return {}
        return m["batches"]

    def _write_manifest(self, batches: Mapping[str, BatchInfo]) -> None:
        body = {
            name: {"start": b.start, "stop": b.stop, "sha256": b.sha256, "n_failed": b.n_failed}
            for name, b in sorted(batches.items())
        }
        write_json_atomic(
            self.path / "manifest.json", {"store_version": STORE_VERSION, "batches": body}
        )

    # -------------------------------------------------------------- verify
    @staticmethod
    def verify_dir(d: Path) -> str | None:
        """Digest of a batch directory if its files match SHA256SUMS, else None."""
        sums = d / "SHA256SUMS"
        try:
            text = sums.read_text()
        except (OSError, UnicodeDecodeError):
            return None
        expected: dict[str, str] = {}
        for line in text.splitlines():
            parts = line.split("  ", 1)
            if len(parts) != 2 or len(parts[0]) != 64:
                return None
            expected[parts[1]] = parts[0]
        files = [f for f in tree_files(d) if f != "SHA256SUMS"]
        if sorted(expected) != files or DATA not in expected:
            return None
        for rel, digest in expected.items():
            try:
                if file_sha256(d / rel) != digest:
                    return None
            except OSError:
                return None
        return hashlib.sha256(text.encode()).hexdigest()

    def _verify_all(self, dirs: list[Path]) -> dict[Path, str | None]:
        """:meth:`verify_dir` of every directory of ``dirs`` (a missing or plain file:
        None), side by side on a few threads: hashing releases the GIL."""
        from warp_scsg.devices import host_map, host_threads

        def one(d: Path) -> str | None:
            return self.verify_dir(d) if d.is_dir() else None

        digests = host_map(one, dirs, host_threads(len(dirs), VERIFY_THREADS), "scsg-verify")
        return dict(zip(dirs, digests, strict=True))

    def scan(self, repair: bool = False) -> list[BatchInfo]:
        """Finished, verified batches, sorted by start.

        With ``repair`` (the caller holds the lock): remove corrupted batches
        and leftovers of interrupted writes, adopt complete batches the
        manifest missed, and rewrite the manifest. Without it nothing is
        changed and bad batches are just left out. Messages go to ``self.log``.
        """
        manifest = self._manifest()
        n_total = int(self.meta.get("n_instances", 0))
        found: dict[str, BatchInfo] = {}
        bdir = self.path / "batches"
        names = sorted(os.listdir(bdir)) if bdir.is_dir() else []
        digests = self._verify_all([bdir / n for n in names if _BATCH_RE.match(n)])
        for name in names:
            d = bdir / name
            m = _BATCH_RE.match(name)
            if not m or not d.is_dir():
                self.log.append(f"unexpected entry batches/{name} ignored")
                continue
            start, stop = int(m.group(1)), int(m.group(2))
            digest = digests[d]
            entry = manifest.get(name)
            bad = None
            if digest is None:
                bad = "its files do not match their checksums (truncated or corrupted)"
            elif not (0 <= start < stop <= n_total):
                bad = f"its range [{start}, {stop}) lies outside the study's {n_total} instances"
            elif isinstance(entry, dict) and entry.get("sha256") not in (None, digest):
                bad = "its checksum list differs from the manifest's digest"
            if bad is not None:
                self.log.append(
                    f"batch {name}: {bad}; "
                    + ("removed, it will be recomputed" if repair else "left out")
                )
                if repair:
                    shutil.rmtree(d, ignore_errors=True)
                continue
            n_failed = int(entry.get("n_failed", 0)) if isinstance(entry, dict) else -1
            if not isinstance(entry, dict):
                self.log.append(f"batch {name}: complete but not in the manifest; adopted")
            found[name] = BatchInfo(start, stop, digest, n_failed)  # type: ignore[arg-type]
        for name in manifest:
            if name not in found and not (bdir / name).exists():
                self.log.append(f"batch {name}: in the manifest but missing; it will be recomputed")
        # disjointness: a batch overlapping an earlier one is dropped
        ordered = sorted(found.values(), key=lambda b: (b.start, b.stop))
        keep: list[BatchInfo] = []
        end = -1
        for b in ordered:
            if b.start < end:
                self.log.append(
                    f"batch {b.name}: overlaps another batch; "
                    + ("removed" if repair else "left out")
                )
                if repair:
                    shutil.rmtree(bdir / b.name, ignore_errors=True)
                continue
            keep.append(b)
            end = b.stop
        if repair:
            fixed = []
            for b in keep:
                if b.n_failed < 0:
                    b = BatchInfo(b.start, b.stop, b.sha256, self._count_failed(b))
                fixed.append(b)
            keep = fixed
            self._write_manifest({b.name: b for b in keep})
            self.clean_tmp()
        return keep

    def _count_failed(self, b: BatchInfo) -> int:
        ds = open_zarr(self.path / "batches" / b.name / DATA)
        return int((ds["status"].values != 0).sum()) if "status" in ds else 0

    def clean_tmp(self) -> None:
        """Remove leftovers of interrupted writes (the caller holds the lock)."""
        tmp = self.path / "tmp"
        if tmp.is_dir():
            for name in os.listdir(tmp):
                shutil.rmtree(tmp / name, ignore_errors=True)
        for stray in self.path.glob(".*.tmp"):
            with contextlib.suppress(OSError):
                stray.unlink()

    def missing_ranges(self, finished: list[BatchInfo]) -> list[tuple[int, int]]:
        """Ranges of instances not in any finished batch."""
        n = int(self.meta["n_instances"])
        out = []
        pos = 0
        for b in sorted(finished, key=lambda b: b.start):
            if b.start > pos:
                out.append((pos, b.start))
            pos = max(pos, b.stop)
        if pos < n:
            out.append((pos, n))
        return out

    # --------------------------------------------------------------- write
    def _commit_dir(self, tmp: Path, dest: Path) -> str:
        sums = sums_text(tmp)
        (tmp / "SHA256SUMS").write_text(sums)
        sync_tree(tmp)
        if dest.exists():
            shutil.rmtree(dest)
        os.rename(tmp, dest)
        fsync_dir(dest.parent)
        return hashlib.sha256(sums.encode()).hexdigest()

    def _staged(self, name: str, ds: Any, history: Any | None) -> Path:
        """A batch written into a fresh folder under ``tmp/`` (the caller commits it or
        removes it)."""
        tmp = self.path / "tmp" / f"{name}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
        tmp.mkdir(parents=True)
        to_zarr(ds, tmp / DATA)
        if history is not None:
            to_zarr(history, tmp / HISTORY)
        return tmp

    @staticmethod
    def _n_failed(ds: Any) -> int:
        return int((np.asarray(ds["status"].values) != 0).sum()) if "status" in ds else 0

    def commit_batch(self, start: int, stop: int, ds: Any, history: Any | None = None) -> BatchInfo:
        """Write one batch atomically without touching the manifest (a distributed
        worker's write; the one manifest writer records it with :meth:`record`). A batch
        already committed under the same name is kept and this copy dropped, so a retried
        or duplicated task leaves exactly one copy of its batch."""
        name = batch_name(start, stop)
        dest = self.path / "batches" / name
        existing = self.verify_dir(dest) if dest.is_dir() else None
        if existing is None:
            tmp = self._staged(name, ds, history)
            try:
                (tmp / "SHA256SUMS").write_text(sums_text(tmp))
                sync_tree(tmp)
                if dest.is_dir() and self.verify_dir(dest) is None:
                    shutil.rmtree(dest, ignore_errors=True)  # a damaged leftover
                try:
                    os.rename(tmp, dest)  # fails where another copy got there first
                    fsync_dir(dest.parent)
                except OSError:
                    if self.verify_dir(dest) is None:
                        raise
            finally:
                if tmp.exists():
                    shutil.rmtree(tmp, ignore_errors=True)
            existing = self.verify_dir(dest)
            if existing is None:  # pragma: no cover - a disk that lost the rename
                raise StoreError(f"{dest}: batch did not verify after its commit")
        return BatchInfo(start, stop, existing, self._n_failed(ds))

    def record(self, infos: Iterable[BatchInfo]) -> None:
        """Add committed batches to the manifest (the one manifest writer: the process
        that holds the store's lock)."""
        current = {b.name: b for b in self._manifest_infos()}
        for info in infos:
            current[info.name] = info
        self._write_manifest(current)

    def write_batch(self, start: int, stop: int, ds: Any, history: Any | None = None) -> BatchInfo:
        """Write one batch atomically and record it in the manifest."""
        info = self.put_batch(start, stop, ds, history)
        self.record([info])
        return info

    def put_batch(self, start: int, stop: int, ds: Any, history: Any | None = None) -> BatchInfo:
        """Write one batch atomically, replacing any copy, without recording it in the
        manifest (the lock holder records several at once with :meth:`record`; a crash
        in between leaves complete batches that :meth:`scan` adopts)."""
        name = batch_name(start, stop)
        tmp = self._staged(name, ds, history)
        try:
            digest = self._commit_dir(tmp, self.path / "batches" / name)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        return BatchInfo(start, stop, digest, self._n_failed(ds))

    def _manifest_infos(self) -> list[BatchInfo]:
        out = []
        for e in self._manifest().values():
            try:
                out.append(
                    BatchInfo(int(e["start"]), int(e["stop"]), str(e["sha256"]), int(e["n_failed"]))
                )
            except (KeyError, TypeError, ValueError):
                continue
        return out

    def write_reference(self, ds: Any) -> None:
        """Write the reference runs atomically (``reference/data``)."""
        tmp = self.path / "tmp" / f"reference.{os.getpid()}.{uuid.uuid4().hex[:8]}"
        tmp.mkdir(parents=True)
        try:
            to_zarr(ds, tmp / DATA)
            self._commit_dir(tmp, self.path / "reference" / "data")
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def has_reference(self) -> bool:
        """Whether complete, verified reference runs are present."""
        d = self.path / "reference" / "data"
        return d.is_dir() and self.verify_dir(d) is not None

    # ---------------------------------------------------------------- read
    def finished_instances(self, finished: list[BatchInfo] | None = None) -> int:
        """Number of instances in finished batches."""
        fin = self.scan() if finished is None else finished
        return sum(b.size for b in fin)

    def attrs(self) -> dict[str, Any]:
        """Dataset attributes from ``store.json`` (contract: study and parameter
        TOML text, seed entropy, package and Warp versions, device)."""
        keep = (
            "store_version",
            "study_toml",
            "params_toml",
            "seed_entropy",
            "package_version",
            "warp_version",
            "device",
            "precision",
            "design_digest",
            "model_fingerprint",
            "n_instances",
            "n_per_point",
            "n_points",
            "sampling_method",
            "created",
        )
        out = {k: self.meta[k] for k in keep if k in self.meta}
        for k in ("groups", "sweep_points", "design_axes", "factors", "factor_groups", "versions"):
            if k in self.meta:
                out[k] = json.dumps(self.meta[k])
        return out

    def open_results(self, allow_incomplete: bool = True) -> Any:
        """All finished instances as one xarray Dataset (sorted by instance).

        Attributes: see :meth:`attrs`, plus ``complete`` (0/1) and
        ``n_missing``. Corrupted batches are left out (and logged).
        """
        import xarray as xr

        fin = self.scan()
        n = int(self.meta["n_instances"])
        done = sum(b.size for b in fin)
        if not fin:
            why = f" ({self.log[0]}; {len(self.log)} problems)" if self.log else ""
            raise StoreError(f"{self.path}: holds no finished batch yet{why}")
        if done < n and not allow_incomplete:
            raise StoreError(
                f"{self.path}: {n - done} of {n} instances missing; "
                f"run 'scsg study resume {self.path}'"
            )
        parts = [open_zarr(self.path / "batches" / b.name / DATA) for b in fin]
        ds = xr.concat(
            parts,
            dim="instance",
            data_vars="all",
            coords="different",
            compat="equals",
            join="exact",
        )
        ds = ds.sortby("instance")
        first = list(parts[0].data_vars)
        ds = ds[first + [v for v in ds.data_vars if v not in first]]
        ds.attrs = self.attrs()
        ds.attrs["complete"] = int(done == n)
        ds.attrs["n_missing"] = int(n - done)
        return ds

    def open_histories(self) -> Any | None:
        """Kept histories of all finished batches, or None when none were kept."""
        import xarray as xr

        parts = []
        for b in self.scan():
            h = self.path / "batches" / b.name / HISTORY
            if h.exists():
                parts.append(open_zarr(h))
        if not parts:
            return None
        ds = xr.concat(parts, dim="hist_instance") if len(parts) > 1 else parts[0]
        ds.attrs = self.attrs()
        return ds.sortby("hist_instance")

    def open_reference(self) -> Any | None:
        """The reference runs (dims ``case``, ``sweep_point``), or None."""
        d = self.path / "reference" / "data"
        if not d.is_dir():
            return None
        if self.verify_dir(d) is None:
            self.log.append("reference runs corrupted; left out (resume recomputes them)")
            return None
        ds = open_zarr(d / DATA)
        ds.attrs.update(self.attrs())
        return ds

    def iter_batches(self) -> Iterator[tuple[BatchInfo, Any]]:
        """Finished batches and their datasets, in order."""
        for b in self.scan():
            yield b, open_zarr(self.path / "batches" / b.name / DATA)


def open_results(path: str | Path, allow_incomplete: bool = True) -> Any:
    """The finished instances of the store at ``path`` as an xarray Dataset."""
    return StudyStore.open(path).open_results(allow_incomplete=allow_incomplete)


def open_reference(path: str | Path) -> Any | None:
    """The reference runs of the store at ``path`` (case x sweep point), or None."""
    return StudyStore.open(path).open_reference()


def open_histories(path: str | Path) -> Any | None:
    """Kept histories of the store at ``path``, or None."""
    return StudyStore.open(path).open_histories()
