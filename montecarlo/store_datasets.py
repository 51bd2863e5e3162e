"""The datasets of a result store: one batch's instances (stats, ``in_`` inputs, sweep
point, sample, design coordinates) and its decimated histories, with the dimension
names and labels of docs/contracts.md ("Store").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .names import MEMBER_NAMES, MESH_NAMES

__all__ = ["dims_for", "label_coords", "batch_dataset", "history_dataset"]

_DIM_NAMES: dict[tuple[int, ...], tuple[str, ...]] = {
    (): (),
    (2,): ("stage",),
    (2, 4): ("stage", "planet"),
    (len(MESH_NAMES),): ("mesh",),
    (len(MEMBER_NAMES),): ("member",),
    (len(MEMBER_NAMES), 2): ("member", "flank"),
}


def dims_for(name: str, trailing: tuple[int, ...]) -> tuple[str, ...]:
    """Dimension names of a variable's trailing shape (after the instance axis); a
    (22, H) array is per mesh and STE harmonic, whatever the parameter file's H."""
    if trailing in _DIM_NAMES:
        return _DIM_NAMES[trailing]
    if len(trailing) == 2 and trailing[0] == len(MESH_NAMES):
        return ("mesh", "harmonic")
    return tuple(f"{name}_dim{k}" for k in range(len(trailing)))


def label_coords(sizes: Mapping[Any, int]) -> dict[str, Any]:
    """Coordinate labels of the named dimensions; ``sizes``: the dataset's dimension
    sizes (the harmonic axis is numbered 1..H)."""
    return {
        "mesh": np.array(MESH_NAMES),
        "member": np.array(MEMBER_NAMES),
        "stage": np.array([3, 4], dtype=np.int32),
        "planet": np.array([1, 2, 3, 4], dtype=np.int32),
        "flank": np.array([0, 1], dtype=np.int32),
        "harmonic": np.arange(1, int(sizes.get("harmonic", 0)) + 1, dtype=np.int32),
    }


def _used_labels(data: Mapping[str, tuple[tuple[str, ...], np.ndarray]]) -> dict[str, Any]:
    """The label coordinates (:func:`label_coords`) of the dimensions that the variables
    ``data`` (name -> (dims, array)) use, in :func:`label_coords`' order: given to the
    Dataset's constructor with the other coordinates, they are the coordinates an
    ``assign_coords`` after it would append, at a third of its cost."""
    sizes: dict[str, int] = {}
    for dims, a in data.values():
        sizes.update(zip(dims, np.shape(a), strict=True))
    return {k: v for k, v in label_coords(sizes).items() if k in sizes}


def batch_dataset(
    instances: np.ndarray,
    stats: Mapping[str, np.ndarray],
    inputs: Mapping[str, np.ndarray],
    sweep_point: np.ndarray,
    sample: np.ndarray,
    attrs: Mapping[str, Any] | None = None,
    design: Mapping[str, np.ndarray] | None = None,
) -> Any:
    """xarray Dataset of one batch: stats, ``in_`` inputs, sweep point and sample, and the
    design axes' values of each instance (``design``: axis name -> (n,)) as coordinates.
    The stats and inputs of one row an instance are held as given, not copied: the
    Dataset is a view of the caller's arrays (an input of one row for all is made one
    row an instance)."""
    import xarray as xr

    n = len(instances)
    data: dict[str, Any] = {}
    for key, arr in stats.items():
        a = np.asarray(arr)
        if a.shape[:1] != (n,):
            raise ValueError(f"stats[{key!r}] has shape {a.shape}, expected leading axis {n}")
        data[key] = (("instance", *dims_for(key, a.shape[1:])), a)
    for key, arr in inputs.items():
        a = np.asarray(arr, dtype=np.float64)
        if a.shape[0] == 1 and n != 1:  # one row for all, made one an instance
            a = np.array(np.broadcast_to(a, (n,) + a.shape[1:]))
        data[f"in_{key}"] = (("instance", *dims_for(key, a.shape[1:])), a)
    data["sweep_point"] = (("instance",), np.asarray(sweep_point, dtype=np.int32))
    data["sample"] = (("instance",), np.asarray(sample, dtype=np.int64))
    ts = np.broadcast_to(np.asarray(inputs["traction_speed"], dtype=np.float64), (n,))
    hb = np.broadcast_to(np.asarray(inputs["coal_hardness"], dtype=np.float64), (n,))
    coords = {
        "instance": np.asarray(instances, dtype=np.int64),
        "traction_speed": (("instance",), np.array(ts)),
        "coal_hardness": (("instance",), np.array(hb)),
    }
    for axis, values in (design or {}).items():
        coords[axis] = (("instance",), np.asarray(values).reshape(n))
    coords.update(_used_labels(data))
    ds = xr.Dataset(data, coords=coords)
    if attrs:
        ds.attrs.update(attrs)
    return ds


def history_dataset(
    instances: np.ndarray, time: np.ndarray, histories: Mapping[str, np.ndarray]
) -> Any:
    """xarray Dataset of decimated histories: dims (hist_instance, time, ...)."""
    import xarray as xr

    data = {}
    for key, arr in histories.items():
        a = np.asarray(arr)
        data[key] = (("hist_instance", "time", *dims_for(key, a.shape[2:])), a)
    coords: dict[str, Any] = {
        "hist_instance": np.asarray(instances, dtype=np.int64),
        "time": np.asarray(time),
    }
    coords.update(_used_labels(data))
    return xr.Dataset(data, coords=coords)
