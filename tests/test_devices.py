"""Several CUDA devices of one host (``--devices``, ``simulation.devices``, device
"cuda:I,J,..." / "all"): the names, the study key, and the one-process-per-device
sharding, whose mechanism runs on the CPU here (each worker's CUDA_VISIBLE_DEVICES and
the per-instance results against one process)."""

from __future__ import annotations

import numpy as np
import pytest

import warp_scsg as ws
from warp_scsg._shard import run_sharded
from warp_scsg.kernels.rk4 import DeviceUnavailableError
from warp_scsg.montecarlo.study import StudyError, devices_to_device, loads_study
from warp_scsg.simulate import check_device_name, device_ids, resolve_device

STUDY = """
schema_version = 1
[study]
name = "devices"
seed = 3
instances_per_point = 2
[sweep]
traction_speed = [3.0]
[simulation]
duration = 0.02
{sim}
"""


def test_device_names():
    for name in ("all", "cuda:0,1", "cuda:3,1,2"):
        assert check_device_name(name) == name
    for bad in ("cuda:0,,1", "cuda:", "cuda:0,", "gpu:0,1", "all:2"):
        with pytest.raises(ValueError, match="unknown device"):
            check_device_name(bad)
    assert device_ids("cuda:0,1") == (0, 1) and device_ids("cuda:2") == (2,)
    assert device_ids("cuda") == (0,) and device_ids("cpu") == ()


def test_a_cpu_host_resolves_all_to_its_cores_and_refuses_named_devices():
    assert resolve_device("all") == "cpu"  # CI has no GPU
    with pytest.raises(DeviceUnavailableError, match=r"'cuda:0,1' requested .* no CUDA device"):
        resolve_device("cuda:0,1")
    with pytest.raises(ValueError, match="twice"):
        devices_to_device("--devices", "1,1")


def test_the_devices_key_and_option():
    assert devices_to_device("--devices", "all") == "all"
    assert devices_to_device("--devices", "0,1") == "cuda:0,1"
    assert devices_to_device("x", [2]) == "cuda:2"
    st = loads_study(STUDY.format(sim="devices = [0, 1]"))
    assert st.simulation.device == "cuda:0,1"
    assert loads_study(st.to_toml()).simulation.device == "cuda:0,1"
    assert loads_study(STUDY.format(sim='devices = "all"')).simulation.device == "all"
    with pytest.raises(StudyError, match="simulation.devices"):
        loads_study(STUDY.format(sim='devices = "gpu"'))
    with pytest.raises(StudyError, match="not both"):
        loads_study(STUDY.format(sim='devices = [0]\ndevice = "cpu"'))


def test_one_process_per_device_sees_its_own_card_and_changes_no_number():
    """Each shard runs in the kept process of its device, whose CUDA_VISIBLE_DEVICES is
    that device alone; the shards' instances, histories included, equal one process's
    run bit for bit (here on the CPU: the sharding is the same on cards)."""
    p = ws.load_params()
    inp = ws.InstanceInputs.nominal(p, 5).replace(traction_speed=np.linspace(1.0, 5.0, 5))
    kw = dict(duration=0.02, window_start=0.01)
    req = ws.HistoryRequest(instances=(1, 4), every=50)
    one = ws.simulate(p, inp, device="cpu", cpu_workers=1, history=req, **kw)
    two = run_sharded(
        p,
        inp,
        2,
        progress=None,
        meta=dict(one.meta),
        history=(1, 4),
        history_every=50,
        devices=(1, 0),
        worker_device="cpu",
        dt=None,
        precision="fp32",
        start="equilibrium",
        **kw,
    )
    assert two.meta["devices"] == [1, 0] and two.meta["visible_devices"] == ["1", "0"]
    for k in one.stats:
        np.testing.assert_array_equal(one.stats[k], two.stats[k], err_msg=k)
    for k in one.histories:
        np.testing.assert_array_equal(one.histories[k], two.histories[k], err_msg=k)
    np.testing.assert_array_equal(one.final_state, two.final_state)


def test_devices_all_on_a_cpu_host_keeps_the_process_pool(tmp_path, capsys):
    import json

    from warp_scsg.montecarlo.cli import main as cli_main

    sp = tmp_path / "s.toml"
    sp.write_text(STUDY.format(sim=""))
    out = tmp_path / "o"
    rc = cli_main(["study", "run", str(sp), "--out", str(out), "--devices", "all", "--no-progress"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "no CUDA device: running on" in captured.out + captured.err
    assert json.loads((out / "store.json").read_text())["device"] == "cpu"
    rc = cli_main(["study", "run", str(sp), "--out", str(tmp_path / "p"), "--devices", "0,1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "'cuda:0,1' requested" in err[0], err


def test_cpu_workers_end_with_their_parent(tmp_path):
    """A study killed with SIGKILL leaves no worker process computing on: the kept pool's
    workers end within seconds of their parent."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "parent.py"
    script.write_text(
        "import time\n"
        "from warp_scsg import _shard\n"
        "if __name__ == '__main__':\n"
        "    pid = _shard._pool(1).submit(__import__('os').getpid).result()\n"
        "    print(pid, flush=True)\n"
        "    _shard._pool(1).submit(time.sleep, 60)\n"
        "    time.sleep(60)\n"
    )
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        os.kill(worker, 0)  # alive
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)

        def alive(pid: int) -> bool:  # a zombie (exited, not yet reaped) counts as gone
            try:
                os.kill(pid, 0)
                with open(f"/proc/{pid}/stat") as f:
                    return f.read().rsplit(")", 1)[1].split()[0] != "Z"
            except (ProcessLookupError, FileNotFoundError):
                return False

        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            if not alive(worker):
                break
            time.sleep(0.2)
        else:
            os.kill(worker, signal.SIGKILL)
            raise AssertionError("the worker outlived its killed parent by 15 s")
    finally:
        if parent.poll() is None:
            parent.kill()


def test_one_cuda_likely_guesses_from_the_name_and_the_driver_files(monkeypatch):
    from warp_scsg import devices

    monkeypatch.delenv("WARP_SCSG_NO_CUDA", raising=False)
    for name, want in (("cuda", True), ("cuda:1", True), ("cpu", False), ("numpy", False)):
        assert devices.one_cuda_likely(name) is want, name
    for many in ("all", "cuda:0,1"):
        assert not devices.one_cuda_likely(many)
    monkeypatch.setenv("WARP_SCSG_NO_CUDA", "1")  # CUDA switched off: no name is likely
    assert not devices.one_cuda_likely("cuda:0")
    monkeypatch.delenv("WARP_SCSG_NO_CUDA")
    monkeypatch.setattr(devices.os.path, "exists", lambda p: p == "/dev/nvidiactl")
    assert devices.one_cuda_likely("auto")
    monkeypatch.setenv("WARP_SCSG_NO_CUDA", "1")
    assert not devices.one_cuda_likely("auto")
    monkeypatch.delenv("WARP_SCSG_NO_CUDA")
    monkeypatch.setattr(devices.os.path, "exists", lambda p: False)
    assert not devices.one_cuda_likely("auto")


def test_host_threads_and_map(monkeypatch):
    """host_threads: one a usable core, within [at_least, at_most] and the pieces;
    host_map keeps the order, on threads or on the caller's thread."""
    from warp_scsg import devices

    monkeypatch.setattr(devices, "usable_cores", lambda: 4)
    assert devices.host_threads(10) == 4 and devices.host_threads(3) == 3
    assert devices.host_threads(10, at_most=2) == 2 and devices.host_threads(0) == 1
    monkeypatch.setattr(devices, "usable_cores", lambda: 1)
    assert devices.host_threads(10) == 1 and devices.host_threads(10, 8, at_least=2) == 2
    items = list(range(50))
    assert devices.host_map(lambda x: x * x, items, 4) == [x * x for x in items]
    assert devices.host_map(lambda x: -x, items, 1) == [-x for x in items]
