"""The store's Zarr writer: what it writes reads back exactly as xarray's own writer's.

``to_zarr`` writes plain Datasets (numeric and fixed-width string variables) itself, one
chunk an array; anything else goes through ``Dataset.to_zarr``. Both must read back
through xarray identical, values, coordinates, attributes and dtypes alike.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from warp_scsg.montecarlo.store_files import (
    _xarray_to_zarr,
    open_zarr,
    to_zarr,
    write_stored_zip,
)


def _batch_like(n: int = 7) -> xr.Dataset:
    """A Dataset with the kinds a batch holds: float and int statistics with NaN and
    infinities, string dimension coordinates, non-dimension coordinates on the instance
    axis, a 4-d input array, a 0-d variable and global attributes."""
    rng = np.random.default_rng(3)
    force = rng.normal(size=(n, 22))
    force[0, 3] = np.nan
    force[1, 4] = np.inf
    force[2, 5] = -np.inf
    return xr.Dataset(
        {
            "mesh_force_max": (("instance", "mesh"), force),
            "status": (("instance",), np.arange(n, dtype=np.int32) % 3),
            "fail_step": (("instance",), np.full(n, -1, dtype=np.int64)),
            "in_pitch_deviation": (("instance", "m", "f", "tooth"), rng.normal(size=(n, 4, 2, 9))),
            "h_sp_planet": (("instance", "stage", "planet"), rng.random((n, 2, 4))),
            "wall": ((), np.float64(1.5)),
        },
        coords={
            "instance": np.arange(10, 10 + n, dtype=np.int64),
            "mesh": np.array([f"m{i:02d}" for i in range(22)]),
            "stage": np.array([3, 4], dtype=np.int32),
            "planet": np.arange(4, dtype=np.int32),
            "grade": (("instance",), np.linspace(5.0, 7.0, n)),
            "label": (("instance",), np.array(["a", "bb", "ccc", "d", "e", "f", "g"][:n])),
        },
        attrs={"device": "cpu", "precision": "fp32", "wall_seconds": 0.5, "n": 7, "ks": [1, 2]},
    )


def _both(ds: xr.Dataset, tmp_path: Path) -> tuple[xr.Dataset, xr.Dataset, Path]:
    fast, ref = tmp_path / "fast.zarr.zip", tmp_path / "xarray.zarr.zip"
    to_zarr(ds, fast)
    _xarray_to_zarr(ds, ref)
    return open_zarr(fast), open_zarr(ref), fast


def test_direct_writer_reads_back_as_xarrays(tmp_path: Path) -> None:
    ds = _batch_like()
    fast, ref, path = _both(ds, tmp_path)
    xr.testing.assert_identical(fast, ref)
    xr.testing.assert_identical(fast, ds)
    for k in ds.variables:
        assert fast[k].dtype == ds[k].dtype, k
    # the direct writer ran: one chunk an array, each file once
    names = zipfile.ZipFile(path).namelist()
    assert len(names) == len(set(names))
    assert "in_pitch_deviation/0.0.0.0" in names and "wall/0" in names


def test_the_zip_is_zipfiles_reading_and_the_same_bytes_every_time(tmp_path: Path) -> None:
    """write_stored_zip: zipfile reads every member back (CRCs checked), a UTF-8 name is
    flagged as such, and a Dataset written twice is one file byte for byte (the dates
    are fixed), which zipfile's own writer is not."""
    members = [("a/.zarray", b"{}"), ("b/0", bytes(range(256)) * 40), ("k_\u03b3/0", b"x")]
    write_stored_zip(tmp_path / "z.zip", members)
    with zipfile.ZipFile(tmp_path / "z.zip") as zf:
        assert zf.testzip() is None
        assert zf.namelist() == [n for n, _ in members]
        assert all(zf.read(n) == b for n, b in members)
        infos = zf.infolist()
        assert infos[2].flag_bits & 0x800 and not infos[0].flag_bits & 0x800
        assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
    ds = _batch_like()
    to_zarr(ds, tmp_path / "one.zip")
    to_zarr(ds, tmp_path / "two.zip")
    assert (tmp_path / "one.zip").read_bytes() == (tmp_path / "two.zip").read_bytes()
    xr.testing.assert_identical(open_zarr(tmp_path / "one.zip"), ds)


@pytest.mark.parametrize("case", ["time", "empty", "object"])
def test_what_it_does_not_take_goes_through_xarray(tmp_path: Path, case: str) -> None:
    ds = _batch_like()
    if case == "time":
        ds["created"] = (("instance",), np.array(["2026-12-24"] * 7, dtype="datetime64[ns]"))
    elif case == "empty":
        ds["none"] = (("instance", "empty"), np.zeros((7, 0)))
    else:
        ds["names"] = (("instance",), np.array(["x"] * 7, dtype=object))
    fast, ref, _ = _both(ds, tmp_path)
    xr.testing.assert_identical(fast, ref)
