"""Device names: which ones the package accepts, what they resolve to on this host.

The one home of device resolution and checking for ``warp_scsg.simulate``, the Monte
Carlo runner and the command line. The kernels keep their own one-device names and
resolution (``kernels.rk4.DEVICE_NAME``, ``kernels.rk4.resolve_device``), which this
module extends by "numpy" (the fp64 NumPy reference) and several CUDA devices of one
host. Warp is imported only when a device is queried.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable
from typing import TypeVar

__all__ = [
    "MULTI_DEVICE",
    "check_device_name",
    "resolve_device",
    "device_ids",
    "device_name",
    "device_free_bytes",
    "usable_cores",
    "host_threads",
    "host_map",
    "one_cuda_likely",
]


#: several CUDA devices of one host: "all" (every CUDA device, else every CPU core) or
#: "cuda:I,J,..." (those devices), one worker process per device
MULTI_DEVICE = re.compile(r"^(all|cuda:\d+(,\d+)+)$")


def check_device_name(device: str) -> str:
    """``device`` when it is a device name the package accepts ("auto", "cpu", "numpy",
    "cuda", "cuda:N", "cuda:I,J,..." or "all"; no device is queried), else a ValueError
    naming it. The one definition of those names: the kernels' one-device names
    (``kernels.rk4.DEVICE_NAME``), "numpy" and :data:`MULTI_DEVICE`."""
    from .kernels.rk4 import check_device_name as _check

    if device == "numpy" or (isinstance(device, str) and MULTI_DEVICE.match(device)):
        return device
    try:
        return _check(device)
    except ValueError:
        raise ValueError(
            f"unknown device {device!r} (use 'auto', 'cpu', 'numpy', 'cuda:N', "
            "'cuda:I,J,...' or 'all')"
        ) from None


#: files that a host with an NVIDIA driver has (Linux): the control node and its version
_NVIDIA_DRIVER_FILES = ("/dev/nvidiactl", "/proc/driver/nvidia/version")


def one_cuda_likely(device: str) -> bool:
    """Whether ``device`` (a name :func:`check_device_name` accepts) probably resolves to
    one CUDA device, as far as the host tells without starting Warp: where CUDA is not
    switched off (``WARP_SCSG_NO_CUDA=1``), "cuda" or "cuda:N", or "auto" where the
    NVIDIA driver's files are present. A guess, for work done ahead of the device's start
    (which :func:`resolve_device` decides); False for "cpu", "numpy" and several
    devices."""
    from .kernels.rk4 import NO_CUDA_ENV

    if os.environ.get(NO_CUDA_ENV) == "1":
        return False
    if device == "cuda" or re.fullmatch(r"cuda:\d+", device):
        return True
    return device == "auto" and any(os.path.exists(f) for f in _NVIDIA_DRIVER_FILES)


def device_ids(device: str) -> tuple[int, ...]:
    """The CUDA device indices of a resolved device name ("cuda:0,1" -> (0, 1),
    "cuda:2" -> (2,)); () for "cpu" and "numpy"."""
    if not device.startswith("cuda"):
        return ()
    ids = device.partition(":")[2] or "0"
    return tuple(int(i) for i in ids.split(","))


def resolve_device(device: str = "auto") -> str:
    """Concrete device: "numpy", "cpu", "cuda:N" or "cuda:I,J,..." ("auto": the first
    CUDA device, else the CPU; "all": every CUDA device, else the CPU). A device that is
    not there is a DeviceUnavailableError, one named twice a ValueError."""
    check_device_name(device)
    if device == "numpy":
        return "numpy"
    from .kernels.rk4 import _wp
    from .kernels.rk4 import resolve_device as _resolve

    if device == "all":
        n = _wp().get_cuda_device_count()
        if n == 0:
            return "cpu"
        return "cuda:0" if n == 1 else "cuda:" + ",".join(str(i) for i in range(n))
    ids = device_ids(device) if device.startswith("cuda:") else ()
    if len(ids) > 1:
        if len(set(ids)) != len(ids):
            raise ValueError(f"device {device!r} names a CUDA device twice")
        from .kernels.rk4 import DeviceUnavailableError

        n = _wp().get_cuda_device_count()
        if max(ids) >= n:
            raise DeviceUnavailableError(
                f"device {device!r} requested but this host has "
                + (
                    "no CUDA device (use cpu, auto or all)"
                    if n == 0
                    else f"{n} (cuda:0 to cuda:{n - 1})"
                )
            )
        return device
    return _resolve("cuda:0" if device == "cuda" else device)


def device_name(device: str) -> str | None:
    """The card's name of a CUDA device ("NVIDIA H100 80GB HBM3"), None for the CPU,
    for "numpy" or where Warp does not tell it."""
    if not device.startswith("cuda"):
        return None
    try:
        from .kernels.rk4 import _wp

        names = [str(_wp().get_device(f"cuda:{i}").name) for i in device_ids(device)]
        if len(names) > 1:
            return f"{len(names)} x {names[0]}" if len(set(names)) == 1 else ", ".join(names)
        return names[0]
    except Exception:  # noqa: BLE001 - a name is a nicety, never an error
        return None


def device_free_bytes(device: str) -> int | None:
    """Free memory of a CUDA device, or available RAM for "cpu"/"numpy" [bytes]."""
    from .kernels.rk4 import device_free_bytes as _free

    if device.startswith("cuda") and "," in device:
        # the least free of the devices, times their count
        ids = device_ids(device)
        free = [_free(f"cuda:{i}") for i in ids]
        return None if any(f is None for f in free) else len(ids) * min(free)
    return _free("cpu" if device == "numpy" else device)


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask on Linux)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


_T = TypeVar("_T")
_R = TypeVar("_R")


def host_threads(tasks: int, at_most: int | None = None, at_least: int = 1) -> int:
    """Host threads for ``tasks`` pieces of work whose NumPy, hashing or I/O releases the
    GIL: one a usable core (at least ``at_least``, for work that mostly waits), at most
    ``at_most`` and never more than the pieces; 1 means: do it on the caller's thread."""
    n = min(tasks, max(usable_cores(), at_least))
    return max(min(n, at_most) if at_most is not None else n, 1)


def host_map(
    fn: Callable[[_T], _R], items: Iterable[_T], threads: int, name: str = "scsg-host"
) -> list[_R]:
    """``fn`` of every item, in order, on ``threads`` host threads (:func:`host_threads`;
    1: on the caller's thread)."""
    if threads <= 1:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(threads, thread_name_prefix=name) as ex:
        return list(ex.map(fn, items))
