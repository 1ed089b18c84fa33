"""How much a node-sampled sphere rises and falls as it rolls over a plane, with its nodes as points and as
the patch model's cells (``sdfdem.kernels.contact_model.patch_cell``).

    python -m benchmarks.cell_bumps [--levels 2,3,4] [--angles 21] [--out benchmarks/results/accuracy]

A 5 mm icosphere (32-cell SDF; E = 1e7 Pa, nu = 0.25, 2000 kg/m^3, e = 0.3) rests on a plane under g,
the patch model, rotation off, turned about y by each of ``--angles`` angles across two node spacings
(``2 sqrt(mean node area) / R``), and settles at the suggested dt for 0.05 s; its rest height is the mean
of the last 500 steps. The same runs with the nodes as points (``Model.node_cell`` zeroed after the
build, the model without cells) give the rest heights of the points' energy. The table gives, per node
count, the mean rest overlap (R - height) over Hertz's (9 W^2 / (16 E*^2 R))^(1/3) and the range of the
rest height over the angles, over Hertz's overlap: the bump a rolling sphere climbs. Writes
``cell_bumps_<device>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings

import numpy as np

from sdfdem import Features, Material, SceneBuilder, Shape
from sdfdem.devices import quiet_warp, resolve_device
from sdfdem.materials import effective_modulus

R = 0.005  # sphere radius [m]
G = 9.81
MATERIAL = Material(2000.0, 1e7, 0.25, restitution=0.3, friction=0.5)


def rest_height(shape: Shape, angle: float, cells: bool, device="cpu") -> tuple[float, float]:
    """(rest height of the centre [m], the particle's mass [kg]) of ``shape`` turned by ``angle`` about y."""
    b = SceneBuilder(gravity=(0.0, 0.0, -G))
    half = 0.5 * angle
    q = (0.0, math.sin(half), 0.0, math.cos(half))
    b.add_particle(shape, MATERIAL, position=(0.0, 0.0, R), orientation=q)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), MATERIAL)
    features = Features(contact_model="patch", rotation=False)
    dt = b.suggest_time_step(features=features).suggested
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = b.build(device, dt=dt, features=features)
    if not cells:
        sim.model.node_cell.zero_()
        sim.model.shape_cell_reach.zero_()
    sim.step(max(int(0.05 / dt) - 500, 0))  # (at least 500 steps of rest follow)
    heights = []
    for _ in range(500):
        sim.step(1)
        heights.append(float(sim.positions()[0, 2]))
    return float(np.mean(heights)), float(sim.masses()[0])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--levels", default="2,3,4", help="icosphere levels (2: 162 nodes, 3: 642, 4: 2562)")
    p.add_argument("--angles", type=int, default=21)
    p.add_argument("--out", default="benchmarks/results/accuracy")
    args = p.parse_args(argv)
    quiet_warp()
    dev = resolve_device(args.device)
    e_star = effective_modulus(MATERIAL, MATERIAL)
    rows = []
    for level in [int(x) for x in args.levels.split(",")]:
        shape = Shape.icosphere(R, subdivisions=level, cells_across=32)
        span = 2.0 * math.sqrt(float(np.mean(shape.node_areas))) / R
        angles = np.linspace(0.0, span, args.angles)
        for cells in (False, True):
            runs = [rest_height(shape, float(a), cells, dev) for a in angles]
            heights = np.array([h for h, _ in runs])
            weight = runs[0][1] * G
            hertz = (9.0 * weight**2 / (16.0 * e_star**2 * R)) ** (1.0 / 3.0)
            rows.append({"nodes": shape.node_count, "nodes_as": "cells" if cells else "points",
                         "angles_rad": angles.tolist(), "rest_height_m": heights.tolist(), "hertz_overlap_m": hertz,
                         "overlap_over_hertz": float(np.mean(R - heights) / hertz),
                         "bump_over_hertz": float(np.ptp(heights) / hertz)})
            print({k: v for k, v in rows[-1].items() if not isinstance(v, list)}, flush=True)
    import warp as wp

    from sdfdem.io.metrics import platform_info

    result = {"command": "python -m benchmarks.cell_bumps " + " ".join(sys.argv[1:] if argv is None else argv),
              "platform": platform_info(dev), "warp": wp.__version__, "rows": rows}
    os.makedirs(args.out, exist_ok=True)
    tag = "cuda" if dev.is_cuda else "cpu"
    with open(os.path.join(args.out, f"cell_bumps_{tag}.json"), "w") as f:
        json.dump(result, f, indent=1)
    lines = [f"A sphere's rest height on a plane over its rolling angle ({result['command'].strip()}; "
             f"{result['platform']['cpu']}, {result['platform']['cpu_count']} cores, Warp {result['warp']})", "",
             "| nodes | nodes as | mean rest overlap / Hertz | rest height's range / Hertz overlap |",
             "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['nodes']} | {r['nodes_as']} | {r['overlap_over_hertz']:.3f} | {r['bump_over_hertz']:.3f} |")
    with open(os.path.join(args.out, f"cell_bumps_{tag}.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
