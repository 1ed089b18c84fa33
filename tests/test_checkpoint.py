"""Checkpoints: a killed run resumes to the same final state; broken or foreign checkpoints are refused."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import sdfdem.io.checkpoint as ck
from sdfdem.io.metrics import read_json
from sdfdem.io.usd import usd_info

SMALL_HOPPER = ["--quiet", "--scale", "0.15", "--particles", "60", "--duration", "0.6", "--min-settle-time", "0.2",
                "--max-settle-time", "0.3", "--sample-every", "0.01"]


def hopper_args(device):
    """A small hopper run; on CUDA in deterministic mode (the CPU is deterministic by default)."""
    return ["run", "hopper", "--device", device, *SMALL_HOPPER] + (["--deterministic"] if device != "cpu" else [])


def cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "sdfdem.app.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=900)


def test_killed_run_resumes_to_the_bit_identical_final_state(tmp_path, device):
    HOPPER = hopper_args(device)
    full = cli(*HOPPER, "--json", "full.json", "--usd", "full.usda", "--usd-every", "400", cwd=tmp_path)
    assert full.returncode == 0, full.stderr
    # the same run, checkpointing every 1000 steps, killed with SIGKILL once it is past step 5000
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sdfdem.app.cli",
            *HOPPER,
            "--json",
            "part.json",
            "--usd",
            "part.usda",
            "--usd-every",
            "400",
            "--checkpoint",
            "ck.npz",
            "--checkpoint-every",
            "1000",
        ],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    path = tmp_path / "ck.npz"
    deadline = time.time() + 600
    killed_at = None
    while time.time() < deadline and child.poll() is None:
        if path.exists():
            try:
                step = ck.read_checkpoint(str(path))["meta"]["step_count"]
            except ck.CheckpointError:
                step = 0
            if step >= 5000:
                child.send_signal(signal.SIGKILL)
                killed_at = step
                break
        time.sleep(0.02)
    child.wait(timeout=60)
    assert killed_at is not None and killed_at < 12000, "the child must be killed mid-run"
    assert child.returncode == -signal.SIGKILL
    assert not (tmp_path / "part.json").exists(), "the killed run never finished"
    resumed = cli(
        "run", "hopper", "--device", device, "--quiet", "--resume", "ck.npz", "--json", "part.json", cwd=tmp_path
    )  # the checkpoint carries the deterministic mode
    assert resumed.returncode == 0, resumed.stderr
    a, b = read_json(str(tmp_path / "full.json")), read_json(str(tmp_path / "part.json"))
    assert b["resumed_from"] and b["steps"] == a["steps"] == 12000
    for key in ("final_positions", "final_orientations", "final_velocities", "final_angular_velocities"):
        assert np.array_equal(a["_arrays"][key], b["_arrays"][key]), key
    assert a["retained"] == b["retained"] and a["door_open_time"] == b["door_open_time"]
    assert a["series"] == b["series"]
    # the USD stream continued where it stopped: the same frames as the uninterrupted run
    ia, ib = usd_info(str(tmp_path / "full.usda")), usd_info(str(tmp_path / "part.usda"))
    assert ia["frames"] == ib["frames"] == 31 and ia["time_codes"] == ib["time_codes"]
    from pxr import Usd, UsdGeom

    sa, sb = Usd.Stage.Open(str(tmp_path / "full.usda")), Usd.Stage.Open(str(tmp_path / "part.usda"))
    pa = UsdGeom.PointInstancer(sa.GetPrimAtPath("/World/Particles"))
    pb = UsdGeom.PointInstancer(sb.GetPrimAtPath("/World/Particles"))
    for t in (0.0, 15.0, 30.0):
        assert np.array_equal(np.array(pa.GetPositionsAttr().Get(t)), np.array(pb.GetPositionsAttr().Get(t)))


def test_two_deterministic_cuda_hopper_runs_are_bit_identical(tmp_path, cuda_device):
    for k in (1, 2):
        out = cli(*hopper_args(cuda_device), "--json", f"run{k}.json", cwd=tmp_path)
        assert out.returncode == 0, out.stderr
    a, b = read_json(str(tmp_path / "run1.json")), read_json(str(tmp_path / "run2.json"))
    assert a["deterministic"] and a["steps"] == b["steps"] > 0
    for key in ("final_positions", "final_orientations", "final_velocities", "final_angular_velocities"):
        assert np.array_equal(a["_arrays"][key], b["_arrays"][key]), key
    assert a["series"] == b["series"]


def _small_run(tmp_path, name="ck.npz", every=50, steps=200):
    from sdfdem.app.runner import run_scene
    from sdfdem.app.scene import option_defaults
    from sdfdem.scenes import get_scene

    scene = get_scene("collision")
    return run_scene(
        scene,
        option_defaults(scene),
        device="cpu",
        steps=steps,
        progress=False,
        checkpoint_path=str(tmp_path / name),
        checkpoint_every_steps=every,
    )


def test_truncated_checkpoint_is_refused_and_the_previous_one_kept(tmp_path):
    _small_run(tmp_path)
    path = tmp_path / "ck.npz"
    prev = tmp_path / "ck.npz.prev"
    assert path.exists() and prev.exists()
    good_prev = ck.read_checkpoint(str(prev))["meta"]["step_count"]
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ck.CheckpointError, match=r"unreadable or truncated.*ck\.npz\.prev"):
        ck.read_checkpoint(str(path))
    assert ck.read_checkpoint(str(prev))["meta"]["step_count"] == good_prev == 150
    # a flipped byte inside an array is caught (by the zip CRC, or else by the payload checksum)
    shutil.copy(prev, path)
    raw = bytearray(path.read_bytes())
    probe = ck.read_checkpoint(str(path))
    marker = probe["state"]["velocity"].tobytes()[:16]
    at = bytes(raw).find(marker)
    assert at > 0
    raw[at] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(ck.CheckpointError, match="corrupt|Bad CRC"):
        ck.read_checkpoint(str(path))


def test_checkpoint_of_another_version_or_scene_is_refused(tmp_path, monkeypatch):
    _small_run(tmp_path)
    written = ck.FORMAT_VERSION
    monkeypatch.setattr(ck, "FORMAT_VERSION", 99)
    with pytest.raises(ck.CheckpointError, match=f"format version {written}; this sdfdem reads version 99"):
        ck.read_checkpoint(str(tmp_path / "ck.npz"))
    monkeypatch.undo()
    out = cli("run", "hopper", "--device", "cpu", "--quiet", "--resume", "ck.npz", cwd=tmp_path)
    assert out.returncode == 2 and "is of scene 'collision', not 'hopper'" in out.stderr
    # same scene name, other options (another shape): the model signature differs
    meta = ck.read_checkpoint(str(tmp_path / "ck.npz"))
    from sdfdem.app.scene import option_defaults
    from sdfdem.scenes import get_scene

    scene = get_scene("collision")
    other = scene(option_defaults(scene, shape="icosahedron")).build("cpu")
    with pytest.raises(ck.CheckpointError, match="belongs to another scene"):
        ck.restore_checkpoint(other, meta)
    assert json.loads(json.dumps(meta["meta"]))["step_count"] == 200
    assert os.path.exists(tmp_path / "ck.npz")
    # the same scene, but contact arrays of another length (a layout of another version): refused by name, and
    # nothing of the simulator it was to go into is changed
    same = scene(option_defaults(scene)).build("cpu")
    before = same.positions().copy()
    meta["contacts"]["wall_spring"] = np.zeros((meta["contacts"]["wall_spring"].shape[0] + 3, 3), np.float32)
    with pytest.raises(ck.CheckpointError, match="entries of 'wall_spring' where this build has"):
        ck.restore_checkpoint(same, meta)
    assert np.array_equal(same.positions(), before) and same.step_count == 0


def test_wall_time_limit_stops_at_a_sample_and_the_run_resumes_to_the_same_state(tmp_path):
    """``max_wall_time`` (``--max-wall-time``) stops a run at its first sample past the limit, analyses what it
    has, and its checkpoint resumes it to the state an unbroken run reaches."""
    from sdfdem.app.runner import run_scene
    from sdfdem.app.scene import option_defaults
    from sdfdem.errors import InputError
    from sdfdem.scenes import get_scene

    scene = get_scene("collision")
    whole = run_scene(scene, option_defaults(scene), device="cpu", steps=200, progress=False)
    assert whole["stopped_at_wall_time"] is None
    cut = run_scene(scene, option_defaults(scene), device="cpu", steps=200, progress=False, max_wall_time=1e-9,
                    checkpoint_path=str(tmp_path / "cut.npz"))
    stop = cut["stopped_at_wall_time"]
    assert stop["of_steps"] == 200 and 0 < stop["step"] < 200 and cut["steps"] == stop["step"]
    assert not ck.read_checkpoint(str(tmp_path / "cut.npz"))["meta"]["finished"]
    resumed = run_scene(scene, None, device="cpu", resume=str(tmp_path / "cut.npz"), progress=False)
    assert resumed["steps"] == 200 and resumed["stopped_at_wall_time"] is None
    for key in ("final_positions", "final_orientations", "final_velocities", "final_angular_velocities"):
        assert np.array_equal(whole["_arrays"][key], resumed["_arrays"][key]), key
    with pytest.raises(InputError, match="max_wall_time"):
        run_scene(scene, option_defaults(scene), device="cpu", steps=10, progress=False, max_wall_time=0.0)
