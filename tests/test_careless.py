"""What a careless or unlucky user does: deep overlaps, contacts driven past the point where they
repel, finished runs resumed, results rewritten, scenes too large for the machine, and messages."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

import sdfdem
from sdfdem import Features, InputError, Material, SceneBuilder, Shape, SimulationError
from sdfdem.app.cli import main
from sdfdem.overlaps import OverlapWarning

R = 0.005  # sphere radius [m]


def _pair(distance: float, *, subdivisions: int = 3, restitution: float = 0.5, speed: float = 0.0):
    b = SceneBuilder()
    s = b.add_shape(Shape.icosphere(R, subdivisions=subdivisions))
    m = b.add_material(Material(2500, 1e7, 0.3, restitution=restitution, friction=0.3))
    b.add_particle(s, m, position=(0.0, 0.0, 0.0), velocity=(0.5 * speed, 0.0, 0.0))
    b.add_particle(s, m, position=(distance, 0.0, 0.0), velocity=(-0.5 * speed, 0.0, 0.0))
    return b


@pytest.mark.parametrize("subdivisions", [2, 3])
@pytest.mark.parametrize("distance", [0.0, 1e-3, 4e-3, 5e-3])
def test_deep_initial_overlap_is_refused_with_the_pair_the_depth_and_the_fix(distance, subdivisions):
    # centres 0-5 mm apart: overlaps of 1-2 radii, which the contact used to merge (or blow apart)
    with pytest.raises(InputError, match=r"particles 0 and 1 start overlapping .*Move them apart"):
        _pair(distance, subdivisions=subdivisions).build(device="cpu", dt=1e-6, time_step_check="off")


def test_overlap_limit_lies_below_the_depth_where_two_spheres_attract(device):
    # two spheres attract once the overlap reaches the smaller radius (a node of the larger reaches the
    # smaller's centre); the refusal limit is half of it, so 0.4 R builds (with a warning), 0.6 R is refused
    with pytest.warns(OverlapWarning):
        _pair(2 * R - 0.4 * R).build(device=device, dt=1e-6, time_step_check="off")
    with pytest.raises(InputError, match="start overlapping"):
        _pair(2 * R - 0.6 * R).build(device=device, dt=1e-6, time_step_check="off")
    with pytest.raises(InputError, match="start overlapping with the centre of 1 inside 0"):
        _pair(0.0).build(device=device, dt=1e-6, time_step_check="off")


@pytest.mark.parametrize("reduction", ["average", "sum"])
@pytest.mark.parametrize("overlap", [0.2e-3, 0.5e-3, 1.0e-3])
def test_mild_overlap_warns_with_the_speed_it_releases(overlap, reduction):
    b = _pair(2 * R - overlap, restitution=1.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = b.build(device="cpu", dt=1e-6, time_step_check="off", features=Features(reduction=reduction))
    message = next(str(w.message) for w in caught if issubclass(w.category, OverlapWarning))
    predicted = float(message.split("at about ")[1].split(" m/s")[0])
    sim.step(4000)  # an elastic contact (e = 1) releases the pair
    v = sim.velocities()[:, 0]
    measured = v[1] - v[0]
    assert measured > 0.0
    assert 0.7 < predicted / measured < 1.3, (predicted, measured)


def test_settled_contacts_do_not_warn():
    # an overlap below 2 % of the radius, as in a settled pack, builds silently
    with warnings.catch_warnings():
        warnings.simplefilter("error", OverlapWarning)
        _pair(2 * R - 0.01 * R).build(device="cpu", dt=1e-6, time_step_check="off")


def test_a_contact_driven_past_the_repulsive_depth_stops_the_run_and_rolls_back(device):
    # 30 m/s with dt = 2e-5: the spheres cross each other's centre within a few steps
    sim = _pair(2 * R + 2e-4, speed=30.0).build(device=device, dt=2e-5, time_step_check="off", check_interval=10)
    x0 = sim.positions()
    with pytest.raises(SimulationError, match=r"contacts too deep to repel.*particles 0 and 1.*rolled back"):
        sim.step(200)
    assert sim.step_count == 0
    np.testing.assert_array_equal(sim.positions(), x0)


def test_a_settling_pack_of_bumpy_rocks_raises_no_false_alarm():
    """The benchmark suite's rock pack (162-node rocks with sharp ridges) at the paper's dt: nodes beside a
    ridge are pushed out through its other face at shallow depth, which is not a contact that pulls."""
    import warnings

    from benchmarks.workloads import granular_pack

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = granular_pack(100, "rock", spacing=1.001, jitter=0.0).build("cpu", dt=5e-5)
    sim.step(2000)  # stopped at step 1400 with "contacts too deep" before the depth bound
    assert sim.step_count == 2000
    assert sim.energies()["kinetic"] < 1e-3


def test_an_impact_the_contact_can_stop_runs_without_a_false_alarm(device):
    # 5 m/s: the Hertz overlap at the turning point is about 1.2 mm, a quarter of the radius
    sim = _pair(2 * R + 2e-4, speed=5.0).build(device=device, dt=2e-6, time_step_check="off", check_interval=10)
    sim.step(1500)
    v = sim.velocities()[:, 0]
    assert v[1] - v[0] > 0.0  # rebounded


def _onto(wall: str, speed: float):
    b = SceneBuilder()
    s = b.add_shape(Shape.icosphere(R, subdivisions=2))
    m = b.add_material(Material(2500, 1e7, 0.3, restitution=0.5))
    b.add_particle(s, m, position=(0.0, 0.0, 1.05 * R), velocity=(0.0, 0.0, -speed))
    if wall == "plate":  # 2 mm thick: a node past its mid-plane is pushed out of the bottom
        b.add_box((0.0, 0.0, -1e-3), (0.1, 0.1, 2e-3), m, name="plate")
    else:
        b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), m, name="floor")
    return b


def test_a_particle_driven_through_a_box_wall_stops_the_run(device):
    sim = _onto("plate", 60.0).build(device=device, dt=5e-5, time_step_check="off", check_interval=5)
    with pytest.raises(SimulationError, match=r"box walls, e.g. particle 0 in wall 'plate', past the box's mid-plane"):
        sim.step(50)
    assert sim.step_count == 0


def test_a_plane_wall_repels_at_any_depth_and_raises_no_alarm(device):
    # the same impact on a plane: the particle sinks past its centre and is still pushed back up
    sim = _onto("floor", 60.0).build(device=device, dt=5e-6, time_step_check="off", check_interval=5)
    sim.step(400)
    assert sim.velocities()[0, 2] > 0.0


def _allocated_bytes(sim) -> int:
    import warp as wp

    total = 0
    for holder in (sim.model, sim.state, sim.contacts):
        for value in vars(holder).values():
            if isinstance(value, wp.array):
                total += value.capacity
    rollback = sim.state.clone()  # the simulator holds one such copy, and one of the persistent pair arrays
    total += sum(a.capacity for a in vars(rollback).values() if isinstance(a, wp.array))
    total += sum(a.capacity for a in sim.contacts.persistent_arrays().values())
    return total


@pytest.mark.parametrize("friction_model", ["spring", "regularised"])
def test_memory_estimate_matches_what_the_build_allocates(friction_model):
    rng = np.random.default_rng(0)
    b = SceneBuilder(gravity=(0, 0, -9.81))
    s = b.add_shape(Shape.icosphere(R, subdivisions=2))
    m = b.add_material(Material(2500, 1e7, 0.3, restitution=0.5, friction=0.4))
    grid = np.stack(np.meshgrid(*[np.arange(6) * 2.5 * R] * 3, indexing="ij"), -1).reshape(-1, 3)
    b.add_particles(s, m, grid + rng.uniform(0, 1e-4, grid.shape) + 2 * R)
    b.add_plane((0, 0, 0), (0, 0, 1), m)
    features = Features(friction_model=friction_model)
    estimate = b.memory_estimate(features=features, neighbors_per_particle=16)
    sim = b.build(device="cpu", dt=1e-5, features=features, neighbors_per_particle=16, time_step_check="off")
    actual = _allocated_bytes(sim)
    assert 0.8 < estimate.total / actual < 1.25, (estimate.total, actual)


def test_a_scene_larger_than_free_memory_is_refused_before_allocation(monkeypatch, device):
    import sdfdem.memory as memory

    real, _ = memory.available_bytes(sdfdem.devices.resolve_device(device))
    assert real is not None and real > 0  # the device's (or the host's) free memory is known
    monkeypatch.setattr(memory, "available_bytes", lambda dev: (1 << 20, "free (test)"))
    with pytest.raises(InputError, match=r"needs about .* GiB, more than 90% of the .* GiB free \(test\).*fewer "
                                         r"particles"):
        _pair(3 * R).build(device=device, dt=1e-6, time_step_check="off")


def test_an_sdf_grid_larger_than_memory_is_refused_before_it_is_built(monkeypatch):
    import sdfdem.memory as memory

    monkeypatch.setattr(memory, "available_bytes", lambda device: (1 << 20, "free (test)"))
    with pytest.raises(InputError, match=r"SDF grid of shape .*coarser SDF"):
        Shape.icosphere(R, cells_across=256).sdf("cpu")


# ---------------------------------------------------------------------- the command line
def _cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip().startswith(f"sdfdem {sdfdem.__version__} (Warp ")


@pytest.mark.parametrize("args, pattern", [
    (["--dt", "-2e-5"], r"option dt \(--dt\) must be > 0, got -2e-05"),
    (["--dt", "nan"], r"option dt \(--dt\) must be a finite number"),
    (["--gap", "-1"], r"option gap \(--gap\) must be >= 0, got -1"),
    (["--speed", "-.5"], r"option speed \(--speed\) must be > 0"),
    (["--subdivisions", "40"], r"option subdivisions \(--subdivisions\) must be in \[0, 7\], got 40"),
    (["--cells-across", "100000"], r"option cells_across \(--cells-across\) must be in \[4, 512\]"),
    (["--seed", "-3"], r"option seed \(--seed\) must be >= 0"),
])
def test_scene_number_options_are_refused_by_name(args, pattern, capsys):
    code, _, err = _cli(["run", "collision", "--device", "cpu", "--quiet", *args], capsys)
    assert code == 2
    assert re.search(pattern, err), err


@pytest.mark.parametrize("args, pattern", [
    (["--steps", "-3"], r"argument --steps: must be >= 1, got -3"),
    (["--steps", "1.5"], r"argument --steps: takes a whole number"),
    (["--time", "-1e-3"], r"argument --time: must be a finite number of seconds > 0"),
    (["--usd-every", "0"], r"argument --usd-every: must be >= 1"),
    (["--checkpoint-interval", "inf"], r"argument --checkpoint-interval: must be a finite number"),
])
def test_run_number_options_are_refused_by_name(args, pattern, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", "collision", "--device", "cpu", "--quiet", *args])
    assert stop.value.code == 2
    assert re.search(pattern, capsys.readouterr().err)


def test_resume_of_a_file_that_is_no_checkpoint_says_so(tmp_path, capsys):
    bogus = tmp_path / "notes.txt"
    bogus.write_text("not a checkpoint\n")
    code, _, err = _cli(["run", "collision", "--device", "cpu", "--quiet", "--resume", str(bogus)], capsys)
    assert code == 2
    assert "is not an sdfdem checkpoint (not a NumPy .npz archive)" in err
    assert "pickle" not in err


def test_finished_run_resumed_does_nothing_unless_extended_and_keeps_its_checkpoint(tmp_path, capsys):
    ck, first = tmp_path / "run.npz", tmp_path / "first.json"
    base = ["run", "collision", "--device", "cpu", "--quiet"]
    assert _cli([*base, "--checkpoint", str(ck), "--checkpoint-every", "500", "--json", str(first)], capsys)[0] == 0
    done = json.loads(first.read_text())["steps"]
    before = ck.read_bytes()
    code, out, _ = _cli([*base, "--resume", str(ck)], capsys)
    assert code == 0 and f"nothing to do: the run in '{ck}' finished at step {done}" in out
    code, out, _ = _cli([*base, "--resume", str(ck), "--steps", str(done)], capsys)
    assert code == 0 and "does not extend it" in out
    assert ck.read_bytes() == before  # nothing was written
    more = tmp_path / "more.json"
    assert _cli([*base, "--resume", str(ck), "--steps", str(done + 300), "--json", str(more)], capsys)[0] == 0
    assert json.loads(more.read_text())["steps"] == done + 300
    kept = tmp_path / f"run.step{done}.npz"
    assert kept.read_bytes() == before  # the checkpoint resumed from is kept whole


def test_analyse_writes_a_new_file_unless_in_place(tmp_path, capsys):
    run = tmp_path / "hopper.json"
    base = ["run", "hopper", "--device", "cpu", "--quiet", "--scale", "0.25", "--particles", "40", "--duration", "0.01",
            "--json", str(run)]
    assert _cli(base, capsys)[0] == 0
    original = run.read_bytes()
    code, out, _ = _cli(["analyse", str(run)], capsys)
    assert code == 0 and "wrote" in out
    assert run.read_bytes() == original
    new = tmp_path / "hopper.reanalysed.json"
    assert json.loads(new.read_text())["reanalysed_by"].startswith("sdfdem")
    code, out, _ = _cli(["analyse", str(run), "--out", "-"], capsys)
    assert code == 0 and json.loads(out)["scene"] == "hopper"
    assert run.read_bytes() == original
    assert _cli(["analyse", str(run), "--in-place"], capsys)[0] == 0
    assert "reanalysed_by" in json.loads(run.read_text())


def test_analyse_of_something_else_is_refused_by_name(tmp_path, capsys):
    for text in ("not json", "[1, 2]"):
        path = tmp_path / "x.json"
        path.write_text(text)
        code, _, err = _cli(["analyse", str(path)], capsys)
        assert code == 2 and str(path) in err and "Traceback" not in err


def test_dry_run_prints_the_memory_estimate_and_builds_nothing(tmp_path, capsys):
    code, out, _ = _cli(["run", "hopper", "--device", "cpu", "--quiet", "--scale", "0.25", "--dry-run",
                         "--json", str(tmp_path / "x.json")], capsys)
    assert code == 0
    assert "memory estimate:" in out and "pair list" in out and "SDF grids" in out and "fits" in out
    assert "time step 5e-05 s: within the guidance" in out
    assert not (tmp_path / "x.json").exists()


def test_quiet_hides_warps_driver_notice():
    run = subprocess.run([sys.executable, "-m", "sdfdem.app.cli", "run", "collision", "--device", "cpu", "--quiet",
                          "--steps", "5"], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "CUDA driver" not in run.stderr and "Warp" not in run.stdout.split("collision:")[0]
