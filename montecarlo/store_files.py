"""The result store's files: its format constants and errors, atomic JSON, the
checksums of a batch directory, syncing, and the Zarr stores in one zip file.

Nothing here knows the store's layout beyond the names of a batch's files
(:mod:`warp_scsg.montecarlo.store` does).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import uuid
import warnings
from pathlib import Path
from typing import Any

__all__ = [
    "STORE_VERSION",
    "READABLE_VERSIONS",
    "STORE_FORMAT",
    "ZARR_FORMAT",
    "DATA",
    "HISTORY",
    "StoreError",
    "StoreLockedError",
    "StoreVersionError",
    "now",
    "fsync_dir",
    "write_json_atomic",
    "read_json",
    "file_sha256",
    "tree_files",
    "sums_text",
    "sync_tree",
    "to_zarr",
    "open_zarr",
]

#: Version written by this package.
STORE_VERSION = 1
#: Versions this package reads.
READABLE_VERSIONS = (1,)
STORE_FORMAT = "warp-scsg-study-store"
ZARR_FORMAT = 2

#: File names inside a batch directory.
DATA = "data.zarr.zip"
HISTORY = "history.zarr.zip"

_CHUNK = 1 << 20


class StoreError(RuntimeError):
    """A store is missing, malformed or unusable; the message says what to do."""


class StoreLockedError(StoreError):
    """Another process holds the store's lock."""


class StoreVersionError(StoreError):
    """The store was written in a version this package does not read."""


# ------------------------------------------------------------------- helpers
def now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def fsync_dir(path: Path) -> None:
    """Sync a directory's entries to disk (so that a rename in it is durable)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def write_json_atomic(path: Path, obj: Any) -> None:
    """Replace ``path`` with ``obj`` as JSON in one ``rename(2)``, synced."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    data = json.dumps(obj, indent=1, sort_keys=True).encode()
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def read_json(path: Path, what: str) -> Any:
    """``path`` as JSON; :class:`StoreError` naming ``what`` where it is unreadable
    (a missing file raises FileNotFoundError)."""
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StoreError(
            f"{path}: {what} is unreadable ({exc.__class__.__name__}: {exc})"
        ) from None


def file_sha256(path: Path) -> str:
    """The sha256 hex digest of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            block = fh.read(_CHUNK)
            if not block:
                break
            h.update(block)
    return h.hexdigest()


def tree_files(root: Path) -> list[str]:
    """Every file below ``root``, as sorted ``/``-separated relative paths."""
    out = []
    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            rel = os.path.relpath(os.path.join(dirpath, f), root)
            out.append(rel.replace(os.sep, "/"))
    return sorted(out)


def sums_text(root: Path, exclude: str = "SHA256SUMS") -> str:
    """The checksum list of the files below ``root`` (``sha256  path`` a line), but
    ``exclude``."""
    lines = [f"{file_sha256(root / rel)}  {rel}" for rel in tree_files(root) if rel != exclude]
    return "\n".join(lines) + "\n"


def sync_tree(root: Path) -> None:
    """Sync every file and directory below ``root`` to disk."""
    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            with open(os.path.join(dirpath, f), "rb+") as fh:
                os.fsync(fh.fileno())
        fsync_dir(Path(dirpath))


def to_zarr(ds: Any, path: Path) -> None:
    """Write a Dataset as a Zarr (format 2) store in one zip file (one file to hash and
    sync).

    A Dataset of plain numeric or fixed-width string variables is written here, one
    Blosc-compressed chunk per array, from the variables and attributes xarray's own
    Zarr encoding gives. zarr-python's writer spends several milliseconds an array in
    its async machinery, which a batch of some fifty arrays pays on every write; the
    store reads back through xarray and zarr unchanged. Anything else (object or time
    dtypes, empty dimensions, attributes JSON cannot hold, a missing codec) goes
    through ``Dataset.to_zarr``."""
    try:
        members = _zarr_v2_members(ds)
    except _NotPlain:
        _xarray_to_zarr(ds, path)
        return
    write_stored_zip(path, members)


#: the DOS date and time of every member of a zip written here: 1980-01-01 00:00, the
#: format's first day, so that one Dataset is one file, byte for byte, whenever written
_ZIP_DATE = (1 << 5) | 1
_ZIP_TIME = 0
#: "made by" version 2.0 on Unix, and the member's mode (-rw-------), as zipfile writes
_ZIP_MADE_BY = (3 << 8) | 20
_ZIP_MODE = 0o600 << 16


def write_stored_zip(path: Path, members: list[tuple[str, bytes]]) -> None:
    """Write ``members`` (name, bytes) as an uncompressed zip file, each member dated
    1980-01-01 00:00: what ``zipfile.ZipFile(path, "w").writestr`` writes but for the
    dates, which make the file depend on its members alone, at a fraction of zipfile's
    Python work a member (a batch has some 160). A file past the format's 32-bit sizes
    or member count is written by zipfile, with its zip64 records."""
    import struct
    import zlib

    total = sum(len(d) for _, d in members) + sum(76 + 2 * len(n.encode()) for n, _ in members)
    if len(members) >= 0xFFFF or total >= 0xFFFFFFFF:
        import zipfile

        with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name, data in members:
                zf.writestr(name, data)
        return
    parts: list[bytes] = []
    central: list[bytes] = []
    offset = 0
    for name, data in members:
        try:
            raw, flags = name.encode("ascii"), 0
        except UnicodeEncodeError:
            raw, flags = name.encode("utf-8"), 0x800  # the name is UTF-8 (APPNOTE 4.4.4)
        crc, size = zlib.crc32(data), len(data)
        local = struct.pack(
            "<IHHHHHIIIHH", 0x04034B50, 20, flags, 0, _ZIP_TIME, _ZIP_DATE, crc, size, size,
            len(raw), 0,
        )  # fmt: skip
        central.append(
            struct.pack(
                "<IHHHHHHIIIHHHHHII",
                0x02014B50,
                _ZIP_MADE_BY,
                20,
                flags,
                0,
                _ZIP_TIME,
                _ZIP_DATE,
                crc,
                size,
                size,
                len(raw),
                0,
                0,
                0,
                0,
                _ZIP_MODE,
                offset,
            )  # fmt: skip
            + raw
        )
        parts += [local, raw, data]
        offset += len(local) + len(raw) + size
    directory = b"".join(central)
    end = struct.pack(
        "<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(directory), offset, 0
    )
    with open(path, "wb") as f:
        f.writelines(parts)
        f.write(directory)
        f.write(end)


class _NotPlain(Exception):
    """A Dataset the direct writer does not take (:func:`to_zarr` falls back)."""


#: the largest buffer Blosc compresses in one call [B] (2**31 less its header): a larger
#: array goes through Dataset.to_zarr, which chunks it
_BLOSC_MAX = 2**31 - 1 - 16

#: the chunk codec, as zarr-python writes it for a format-2 array by default
_BLOSC = {"id": "blosc", "cname": "lz4", "clevel": 5, "shuffle": 1, "blocksize": 0}


def _zarr_v2_members(ds: Any) -> list[tuple[str, bytes]]:
    """The files of the Zarr format-2 store of ``ds`` (name, bytes), one chunk an array.

    The variables and attributes are the ones xarray's Zarr backend writes (its CF
    coordinate and variable encoding); raises :class:`_NotPlain` for what this writer
    does not take."""
    import math

    import numpy as np

    try:
        import numcodecs
        from xarray import conventions
        from xarray.backends.zarr import encode_zarr_attr_value, encode_zarr_variable
    except ImportError as exc:
        raise _NotPlain(str(exc)) from exc

    def dumps(obj: Any) -> bytes:
        try:
            # no indent: an indented dump runs Python's encoder, not the C one
            return json.dumps(obj, allow_nan=False).encode()
        except (TypeError, ValueError) as exc:
            raise _NotPlain(str(exc)) from exc

    def attrs_of(raw: Any) -> dict[str, Any]:
        return {str(k): encode_zarr_attr_value(v) for k, v in raw.items()}

    def fill_json(value: Any, dtype: Any) -> Any:
        if value is None:
            return None
        v = np.asarray(value, dtype=dtype).item()
        if isinstance(v, float) and not math.isfinite(v):
            return "NaN" if math.isnan(v) else ("Infinity" if v > 0 else "-Infinity")
        if isinstance(v, (bool, int, float)):
            return v
        raise _NotPlain(f"fill value {value!r}")

    if any(v.encoding for v in ds.variables.values()):
        raise _NotPlain("a variable carries an encoding")
    # xarray's encoding API is not a promise across its versions: what raises here
    # sends the Dataset through Dataset.to_zarr
    encoding_errors = (TypeError, ValueError, AttributeError, NotImplementedError)
    try:
        variables, global_attrs = conventions.encode_dataset_coordinates(ds)
    except encoding_errors as exc:
        raise _NotPlain(str(exc)) from exc
    blosc = numcodecs.get_codec(dict(_BLOSC))
    out = [(".zgroup", dumps({"zarr_format": 2})), (".zattrs", dumps(attrs_of(global_attrs)))]
    for name, var in variables.items():
        if not isinstance(name, str) or "/" in name or name.startswith("."):
            raise _NotPlain(f"variable name {name!r}")
        try:
            enc = encode_zarr_variable(var, name=name, zarr_format=2)
        except encoding_errors as exc:
            raise _NotPlain(f"{name}: {exc}") from exc
        data = np.asarray(enc.values, order="C")  # (ascontiguousarray makes 0-d 1-d)
        if data.dtype.kind not in "biufU" or 0 in data.shape or data.nbytes > _BLOSC_MAX:
            raise _NotPlain(f"{name}: dtype {data.dtype}, shape {data.shape}")
        attrs = attrs_of(enc.attrs)
        fill = fill_json(attrs.pop("_FillValue", None), data.dtype)
        attrs["_ARRAY_DIMENSIONS"] = [str(d) for d in enc.dims]
        meta = {
            "shape": list(data.shape),
            "chunks": list(data.shape),
            "dtype": data.dtype.str,
            "fill_value": fill,
            "order": "C",
            "filters": None,
            "dimension_separator": ".",
            "compressor": dict(_BLOSC),
            "zarr_format": 2,
        }
        out.append((f"{name}/.zarray", dumps(meta)))
        out.append((f"{name}/.zattrs", dumps(attrs)))
        key = ".".join("0" for _ in data.shape) or "0"
        out.append((f"{name}/{key}", bytes(blosc.encode(data))))
    return out


def _xarray_to_zarr(ds: Any, path: Path) -> None:
    """``Dataset.to_zarr`` into one zip file."""
    from zarr.storage import ZipStore

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        store = ZipStore(path, mode="w")
        try:
            ds.to_zarr(store, mode="w", consolidated=False, zarr_format=ZARR_FORMAT)
        finally:
            store.close()


def open_zarr(path: Path) -> Any:
    """Read a Dataset written by :func:`to_zarr` fully into memory."""
    import xarray as xr
    from zarr.storage import ZipStore

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        store = ZipStore(path, mode="r")
        try:
            ds = xr.open_dataset(store, engine="zarr", chunks=None, consolidated=False)
            return ds.load()
        finally:
            store.close()
