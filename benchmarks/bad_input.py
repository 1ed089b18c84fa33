"""Try every bad input of docs/bad-input.md as a user would and print the table: what was tried, what
the user sees (the first line of the message) and what is left on disk afterwards.

    python -m benchmarks.bad_input > table.md      (CPU; a minute)
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import tempfile
import warnings

import numpy as np
import trimesh
import warp as wp

from sdfdem import Material, SceneBuilder, SdfdemError, Shape
from sdfdem.app.cli import main

wp.config.quiet = True  # Warp's banner and module loads would interleave with the table


def _pair(distance, speed=0.0, dt=1e-6):
    b = SceneBuilder()
    s = b.add_shape(Shape.icosphere(0.005, subdivisions=3))
    m = b.add_material(Material(2500, 1e7, 0.3, restitution=0.5, friction=0.3))
    b.add_particle(s, m, position=(0, 0, 0), velocity=(speed / 2, 0, 0))
    b.add_particle(s, m, position=(distance, 0, 0), velocity=(-speed / 2, 0, 0))
    sim = b.build(device="cpu", dt=dt, time_step_check="off", check_interval=10)
    sim.step(200)


def _mesh(mesh):
    Shape.from_trimesh(mesh).sdf("cpu")


def _file(content: bytes, suffix: str, folder: str):
    path = os.path.join(folder, "part" + suffix)
    with open(path, "wb") as f:
        f.write(content)
    Shape.from_file(path)


def _cli(folder: str, *args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as stop:
            code = stop.code
    text = (err.getvalue().strip().splitlines() or [""])[-1] or (out.getvalue().strip().splitlines() or [""])[-1]
    return code, text


def _listing(folder: str) -> str:
    names = sorted(os.listdir(folder))
    return ", ".join(names) if names else "nothing"


def main_table() -> None:
    rows = []
    work = tempfile.mkdtemp(prefix="sdfdem-bad-input-")

    def python_case(label, fn):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                fn()
                seen = "runs" + (f"; warns: {caught[-1].message}" if caught else "")
            except SdfdemError as exc:
                seen = f"{type(exc).__name__}: {exc}"
        rows.append((label, seen.splitlines()[0], "n/a (nothing written)"))

    python_case("two 5 mm spheres, centres 0 mm apart", lambda: _pair(0.0))
    python_case("two 5 mm spheres, centres 1 mm apart", lambda: _pair(1e-3))
    python_case("two 5 mm spheres, centres 4 mm apart", lambda: _pair(4e-3))
    python_case("two 5 mm spheres, centres 8 mm apart (20 % overlap)", lambda: _pair(8e-3))
    python_case("two 5 mm spheres at 30 m/s, dt = 2e-5 s", lambda: _pair(0.0102, speed=30.0, dt=2e-5))
    python_case("Material(density=nan, ...)", lambda: Material(float("nan"), 1e7, 0.3))
    python_case("Material(youngs_modulus=1e-300, ...)", lambda: Material(2500, 1e-300, 0.3))
    python_case("Shape.icosphere(0.005, subdivisions=40)", lambda: Shape.icosphere(0.005, subdivisions=40))
    python_case("Shape.icosphere(1e-300)", lambda: Shape.icosphere(1e-300))
    python_case("SceneBuilder(gravity='down')", lambda: SceneBuilder(gravity="down"))
    box = trimesh.creation.box()
    triangle = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    python_case("a mesh of one triangle", lambda: _mesh(triangle))
    python_case("an empty mesh", lambda: _mesh(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))))
    python_case("a box with one face missing", lambda: _mesh(trimesh.Trimesh(box.vertices, box.faces[:-1],
                                                                              process=False)))
    python_case("two overlapping boxes in one mesh", lambda: _mesh(trimesh.util.concatenate(
        [trimesh.creation.box(), trimesh.creation.box().apply_translation((0.5, 0, 0))])))
    python_case("a box 1e30 m across", lambda: _mesh(trimesh.creation.box(extents=(1e30, 1e30, 1e30))))
    python_case("Shape.from_file of random bytes (.stl)", lambda: _file(bytes(range(256)) * 8, ".stl", work))
    python_case("Shape.from_file of an empty .obj", lambda: _file(b"", ".obj", work))

    def cli_case(label, *args, files=()):
        folder = tempfile.mkdtemp(dir=work)
        for name, content in files:
            with open(os.path.join(folder, name), "w") as f:
                f.write(content)
        before = {n: open(os.path.join(folder, n), "rb").read() for n in os.listdir(folder)}
        code, text = _cli(folder, *[a.replace("{dir}", folder) for a in args])
        after = {n: open(os.path.join(folder, n), "rb").read() for n in os.listdir(folder)}
        kept = all(after.get(n) == v for n, v in before.items())
        left = _listing(folder)
        rows.append((label, f"exit {code}: {text}", f"{left}" + ("" if kept else " (an input was changed!)")))

    run = ["run", "collision", "--device", "cpu", "--quiet", "--json", "{dir}/run.json"]
    cli_case("`--dt -2e-5`", *run, "--dt", "-2e-5")
    cli_case("`--gap -1`", *run, "--gap", "-1")
    cli_case("`--speed nan`", *run, "--speed", "nan")
    cli_case("`--subdivisions 40`", *run, "--subdivisions", "40")
    cli_case("`--steps -3`", *run, "--steps", "-3")
    cli_case("`--time inf`", *run, "--time", "inf")
    cli_case("`--resume notes.txt` (a text file)", *run, "--resume", "{dir}/notes.txt",
             files=[("notes.txt", "not a checkpoint\n")])
    folder = tempfile.mkdtemp(dir=work)
    _cli(folder, *[a.replace("{dir}", folder) for a in run], "--checkpoint", f"{folder}/ck.npz")
    before = open(f"{folder}/ck.npz", "rb").read()
    code, text = _cli(folder, "run", "collision", "--device", "cpu", "--quiet", "--resume", f"{folder}/ck.npz")
    same = open(f"{folder}/ck.npz", "rb").read() == before
    rows.append(("`--resume` of a finished run's checkpoint", f"exit {code}: {text.replace(folder + '/', '')}",
                 _listing(folder) + ("; ck.npz unchanged" if same else "; ck.npz CHANGED")))
    code, text = _cli(folder, "run", "collision", "--device", "cpu", "--quiet", "--resume", f"{folder}/ck.npz",
                      "--steps", "2000")
    kept = os.path.isfile(f"{folder}/ck.step1550.npz") and open(f"{folder}/ck.step1550.npz", "rb").read() == before
    rows.append(("the same with `--steps 2000`", f"exit {code}: {text}",
                 _listing(folder) + ("; ck.step1550.npz is the resumed-from checkpoint" if kept else "")))
    hop = tempfile.mkdtemp(dir=work)
    _cli(hop, "run", "hopper", "--device", "cpu", "--quiet", "--scale", "0.25", "--particles", "40", "--duration",
         "0.01", "--json", f"{hop}/hopper.json")
    before = open(f"{hop}/hopper.json", "rb").read()
    code, text = _cli(hop, "analyse", f"{hop}/hopper.json")
    same = open(f"{hop}/hopper.json", "rb").read() == before
    rows.append(("`sdfdem analyse hopper.json`", f"exit {code}: {text}",
                 _listing(hop) + ("; hopper.json unchanged" if same else "; hopper.json CHANGED")))
    cli_case("`sdfdem analyse` of a text file", "analyse", "{dir}/x.json", files=[("x.json", "not json")])
    code, text = _cli(work, "run", "hopper", "--device", "cpu", "--quiet", "--dry-run")
    rows.append(("`sdfdem run hopper --dry-run`", f"exit {code}: {text}", "nothing written"))
    shutil.rmtree(work)

    print("| input | what the user sees | left on disk |")
    print("|---|---|---|")
    for label, seen, left in rows:
        seen = seen.replace("|", "\\|").replace(work, "…")
        print(f"| {label} | {seen} | {left} |")


if __name__ == "__main__":
    main_table()
