"""A box resting on another: how far above the lower box the upper one rests, over node counts, SDF
resolutions and twists, under each contact model.

    python -m benchmarks.box_stack --device cpu --label new [--scenes stack,mesh_table,box_table]

Two 2 x 2 x 1 cm slabs (E = 1e7 Pa, e = 0.3, mu = 0.5) on a floor; the upper one shifted (3, 2) mm off the
lower's centre, so that it hangs over two of its edges, and turned 0, 30 or 45 deg about the vertical;
0.3 s of settling at dt = 2e-5 s. The lift is the upper centre's height over the lower's, less the slab's
height [m]: the Hertz overlap (about -1 um under the patch model, -31 um under the paper's per-node rule,
whose per-node stiffness is one Hertz contact's) when the faces carry the weight, positive when something
holds the upper box above the face. Boxes of ``Shape.box(..., subdivisions=k)``: 26, 98, 386, 1,538 nodes.

The tables (``mesh_table``, ``box_table``): one slab on a 10 x 10 x 2 cm table (a closed mesh wall, or a box
wall), its centre 3 mm inside the table's edge and turned 0 or 30 deg, so that its face hangs over the edge;
32 SDF cells across, each model. The lift is the slab's height over the table's top, less half its own; a slab
that tips over the edge (its centre below the table's top at the end, or out of the scene's domain, which
stops the run) is recorded as fallen.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np
import warp as wp

from sdfdem import Features, Material, SceneBuilder, Shape, SimulationError
from sdfdem.devices import quiet_warp, resolve_device
from sdfdem.io.metrics import platform_info
from sdfdem.transforms import quat_from_euler_deg

SIDE, HEIGHT = 0.02, 0.01


def lift(device, model: str, subdivisions: int, cells_across: int, twist: float) -> dict:
    shape = Shape.box(SIDE, SIDE, HEIGHT, subdivisions=subdivisions, cells_across=cells_across)
    mat = Material(2000.0, 1e7, 0.2, restitution=0.3, friction=0.5)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mat, name="floor")
    b.add_particle(shape, mat, position=(0.0, 0.0, 0.5 * HEIGHT + 3e-4))
    b.add_particle(shape, mat, position=(0.003, 0.002, 1.5 * HEIGHT + 8e-4), orientation=quat_from_euler_deg(z=twist))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = b.build(device, dt=2e-5, features=Features(contact_model=model))
    sim.step(15000)
    z = sim.positions()[:, 2]
    mg = 2.0 * sim.masses()[0] * 9.81
    return {"model": model, "subdivisions": subdivisions, "nodes": shape.node_count, "cells_across": cells_across,
            "twist_deg": twist, "lift_m": float(z[1] - z[0] - HEIGHT),
            "floor_over_weight": float(-sim.wall_reactions()[0][2] / mg)}


def table_lift(device, table: str, model: str, subdivisions: int, twist: float) -> dict:
    import trimesh

    shape = Shape.box(SIDE, SIDE, HEIGHT, subdivisions=subdivisions, cells_across=32)
    mat = Material(2000.0, 1e7, 0.2, restitution=0.3, friction=0.5)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    if table == "mesh_table":  # top face at z = 0, edge at x = 0.05
        b.add_mesh_wall(trimesh.creation.box((0.1, 0.1, 0.02)), mat, position=(0.0, 0.0, -0.01), name="table")
    else:
        b.add_box((0.0, 0.0, -0.01), (0.1, 0.1, 0.02), mat, name="table")
    b.add_particle(shape, mat, position=(0.047, 0.0, 0.5 * HEIGHT + 3e-4), orientation=quat_from_euler_deg(z=twist))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = b.build(device, dt=2e-5, features=Features(contact_model=model))
    row = {"scene": table, "model": model, "subdivisions": subdivisions, "nodes": shape.node_count,
           "cells_across": 32, "twist_deg": twist}
    try:
        sim.step(15000)
    except SimulationError as err:  # tipped over the edge and fell out of the scene's domain
        return {**row, "fell": True, "fell_at_s": sim.time, "error": str(err).splitlines()[0]}
    x = sim.positions()[0]
    fell = bool(x[2] < 0.0)  # its centre below the table's top: it tipped over the edge
    return {**row, "fell": fell, "lift_m": float(x[2] - 0.5 * HEIGHT),
            "shift_m": float(np.linalg.norm(x[:2] - [0.047, 0.0])),
            "floor_over_weight": float(-sim.wall_reactions()[0][2] / (sim.masses()[0] * 9.81))}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--label", default="this tree", help="names the tree in the result file")
    p.add_argument("--models", default="node,patch")
    p.add_argument("--scenes", default="stack,mesh_table,box_table")
    p.add_argument("--out", default="benchmarks/results/accuracy")
    args = p.parse_args(argv)
    quiet_warp()
    dev = resolve_device(args.device)
    t0 = time.perf_counter()
    rows = []
    scenes = args.scenes.split(",")
    for model in args.models.split(",") if "stack" in scenes else []:
        for cells in (16, 32, 64):
            for level in (1, 2, 3, 4):
                for twist in (0.0, 30.0, 45.0):
                    rows.append({"scene": "stack", **lift(dev, model, level, cells, twist)})
                    r = rows[-1]
                    print(f"{model} {cells} cells {r['nodes']} nodes twist {twist:.0f}: "
                          f"lift {1e6 * r['lift_m']:.1f} um, floor {r['floor_over_weight']:.4f} m g", flush=True)
    for model in args.models.split(","):
        for table in [t for t in scenes if t.endswith("_table")]:
            for level in (2, 3, 4):
                for twist in (0.0, 30.0):
                    rows.append(table_lift(dev, table, model, level, twist))
                    r = rows[-1]
                    head = f"{model} {table} {r['nodes']} nodes twist {twist:.0f}:"
                    if r["fell"] and "fell_at_s" in r:
                        print(f"{head} fell off and left the scene at {r['fell_at_s']:.3f} s", flush=True)
                    elif r["fell"]:
                        print(f"{head} fell off (centre {1e3 * r['lift_m']:.1f} mm from resting)", flush=True)
                    else:
                        print(f"{head} lift {1e6 * r['lift_m']:.1f} um, shift {1e3 * r['shift_m']:.2f} mm, "
                              f"table {r['floor_over_weight']:.4f} m g", flush=True)
    command = "python -m benchmarks.box_stack " + " ".join(sys.argv[1:] if argv is None else argv)
    result = {"label": args.label, "command": command,
              "warp": wp.config.version, "platform": platform_info(dev), "wall_time_s": time.perf_counter() - t0,
              "rows": rows}
    os.makedirs(args.out, exist_ok=True)
    tag = "cpu" if dev.is_cpu else "cuda"
    path = os.path.join(args.out, f"box_stack_{tag}_{args.label.replace(' ', '_')}.json")
    with open(path, "w") as f:
        json.dump(result, f, indent=1)
    print(path)


if __name__ == "__main__":
    main()
