"""Hostile input, drawn by Hypothesis with a fixed seed (``derandomize``) and a bounded number of
examples: every builder argument, mesh and command-line option either runs or is refused with an
sdfdem error; nothing escapes from inside numpy, trimesh or Warp, and a refused run writes nothing."""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sdfdem import Material, SceneBuilder, SdfdemError, Shape
from sdfdem.app.cli import main

FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

#: Numbers a careless user or a broken upstream script passes.
HOSTILE = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e-300, 1e300, -2e-5, 7, True, None, "0.1", [1.0], np.float32(3.0)]


#: The builder's inputs with values that run; each example replaces one of them by a hostile value.
GOOD = {"density": 2500.0, "modulus": 1e7, "poisson": 0.3, "restitution": 0.5, "friction": 0.3, "rolling": 0.05,
        "radius": 0.005, "subdivisions": 1, "position": (0.0, 0.0, 0.02), "velocity": (0.0, 0.0, -0.1),
        "gravity": (0.0, 0.0, -9.81), "normal": (0.0, 0.0, 1.0), "dt": 1e-5, "neighbors": 8, "skin": 1e-3,
        "check_interval": 10}
VECTORS = [(math.nan, 0.0, 0.0), (0.0, 0.0), "xyz", (1e300, 0.0, 0.0), (0.0, 0.0, math.inf), (0.0, 0.0, 0.0),
           [[0.0, 0.0, 0.0]], None]


def _build_and_step(v: dict):
    b = SceneBuilder(gravity=v["gravity"])
    shape = b.add_shape(Shape.icosphere(v["radius"], subdivisions=v["subdivisions"]))
    mat = b.add_material(Material(v["density"], v["modulus"], v["poisson"], restitution=v["restitution"],
                                  friction=v["friction"], rolling_friction=v["rolling"]))
    b.add_particle(shape, mat, position=v["position"], velocity=v["velocity"])
    b.add_plane((0.0, 0.0, 0.0), v["normal"], mat)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = b.build(device="cpu", dt=v["dt"], neighbors_per_particle=v["neighbors"], skin=v["skin"],
                      check_interval=v["check_interval"])
        sim.step(3)
    return sim


def test_the_fuzzed_builder_scene_runs_as_given():
    sim = _build_and_step(GOOD)
    assert sim.step_count == 3 and np.all(np.isfinite(sim.positions()))


@FUZZ
@given(field=st.sampled_from(sorted(GOOD)), number=st.sampled_from(HOSTILE + [-3, 0, 10**9, 2.5]),
       vector=st.sampled_from(VECTORS))
def test_builder_runs_or_refuses_by_name(field, number, vector):
    values = dict(GOOD)
    values[field] = vector if isinstance(GOOD[field], tuple) else number
    try:
        sim = _build_and_step(values)
    except SdfdemError:
        return  # refused (or stopped) with a named error
    assert np.all(np.isfinite(sim.positions())), (field, values[field])


def _meshes():
    box = trimesh.creation.box()
    two = trimesh.util.concatenate([trimesh.creation.box(), trimesh.creation.box().apply_translation((0.5, 0, 0))])
    touching = trimesh.util.concatenate([trimesh.creation.box(), trimesh.creation.box().apply_translation((1, 1, 0))])
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-1], process=False)
    degenerate = trimesh.Trimesh(np.vstack([box.vertices, box.vertices[:1]]),
                                 np.vstack([box.faces, [[0, 8, 0]]]), process=False)
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]], process=False)
    return {
        "empty": trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int)),
        "one triangle": trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False),
        "flat": flat,
        "open": open_box,
        "inside out": trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False),
        "degenerate face": degenerate,
        "self-intersecting": two,
        "non-manifold (edge-sharing boxes)": touching,
        "nan vertex": trimesh.Trimesh(np.where(np.arange(8)[:, None] == 3, np.nan, box.vertices), box.faces,
                                      process=False),
        "huge": trimesh.creation.box(extents=(1e30, 1e30, 1e30)),
        "tiny": trimesh.creation.box(extents=(1e-30, 1e-30, 1e-30)),
        "valid box": box,
    }


MESHES = _meshes()


@FUZZ
@given(name=st.sampled_from(sorted(MESHES)), repair=st.booleans(), scale=st.sampled_from([1.0, 0.01, 1e-3]),
       cells=st.sampled_from([2, 16, 32, 10**6]))
def test_meshes_become_shapes_or_are_refused_by_name(name, repair, scale, cells):
    mesh = MESHES[name].copy()
    if len(mesh.vertices):
        mesh.apply_scale(scale)
    try:
        shape = Shape.from_trimesh(mesh, name=name, repair=repair, cells_across=cells)
        b = SceneBuilder()
        s = b.add_shape(shape)
        m = b.add_material(Material(2500.0, 1e7, 0.3))
        b.add_particle(s, m, position=(0.0, 0.0, 0.0))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            b.build(device="cpu", dt=1e-6).step(2)
    except SdfdemError:
        return
    assert name in ("valid box", "inside out", "open", "degenerate face", "huge", "tiny", "non-manifold "
                    "(edge-sharing boxes)") or repair, f"{name!r} was accepted"


@pytest.mark.parametrize("content", [b"", b"not a mesh at all\n", bytes(range(256)) * 8, b"solid x\nendsolid x\n"])
@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".xyz"])
def test_files_that_are_not_meshes_are_refused_by_name(tmp_path, content, suffix):
    path = tmp_path / f"part{suffix}"
    path.write_bytes(content)
    with pytest.raises(SdfdemError, match="part"):
        Shape.from_file(path)


#: Option values typed wrong.
TYPED = ["nan", "inf", "-inf", "-1", "0", "1e308", "-2e-5", "abc", "", "1e-30", "3.5", "--steps"]


@FUZZ
@given(option=st.sampled_from(["--speed", "--gap", "--dt", "--cells-across", "--subdivisions", "--seed",
                               "--sample-every", "--steps", "--time", "--usd-every", "--checkpoint-every",
                               "--orientation", "--shape", "--device"]),
       value=st.sampled_from(TYPED))
def test_cli_runs_or_refuses_by_name_and_writes_nothing_when_refused(tmp_path_factory, option, value):
    out = tmp_path_factory.mktemp("cli")
    json_path = os.path.join(out, "run.json")
    args = ["run", "collision", "--quiet", "--device", "cpu", "--json", json_path, option, value]
    if option not in ("--steps", "--time"):
        args += ["--steps", "3"]
    try:
        code = main(args)
    except SystemExit as stop:  # argparse's refusal names the argument
        code = stop.code
    assert code in (0, 2)
    if code == 2:
        assert not os.listdir(out), "a refused run left files behind"
    else:
        assert os.path.isfile(json_path)
