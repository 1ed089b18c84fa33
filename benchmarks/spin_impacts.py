"""Kinetic energy of elastic impacts of counter-rotating spheres, per contact model (the energy a model
gains or loses from facets and from its set of touching points changing during a contact).

    python -m benchmarks.spin_impacts [--levels 2,3] [--seeds 3] [--out benchmarks/results/accuracy]

Two 5 mm icospheres (E = 1e7 Pa, 1200 kg/m^3, e = 1, no friction) at random orientations meet head-on
at 0.5 m/s, spinning at +-200 rad/s about an axis across the line of centres, at a quarter of the
suggested dt. Without friction or damping the kinetic energy after the impact must equal the energy
before: the table gives KE_after / KE_before per seed, and each sphere's spin after over before.
Writes ``spin_impacts_<device>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings

import numpy as np

from sdfdem import Features, Material, SceneBuilder, Shape
from sdfdem.devices import quiet_warp, resolve_device
from sdfdem.transforms import random_quaternion

R = 0.005  # sphere radius [m]
MODELS = {"node-average (paper)": ("node", "average"), "node-sum": ("node", "sum"), "patch": ("patch", "sum")}


def impact(level: int, model: str, seed: int, device="cpu", spin: float = 200.0, speed: float = 0.5):
    """(KE after / KE before, spin after / before of both spheres (2,)) of one elastic impact."""
    contact_model, reduction = MODELS[model]
    b = SceneBuilder()
    s = b.add_shape(Shape.icosphere(R, subdivisions=level, cells_across=32))
    m = b.add_material(Material(1200.0, 1e7, 0.3, restitution=1.0, friction=0.0))
    rng = np.random.default_rng(seed)
    gap = 1e-4
    b.add_particle(s, m, position=(-R - gap, 0.0, 0.0), velocity=(0.5 * speed, 0.0, 0.0),
                   angular_velocity=(0.0, 0.0, spin), orientation=random_quaternion(rng))
    b.add_particle(s, m, position=(R + gap, 0.0, 0.0), velocity=(-0.5 * speed, 0.0, 0.0),
                   angular_velocity=(0.0, 0.0, -spin), orientation=random_quaternion(rng))
    features = Features(contact_model=contact_model, reduction=reduction)
    guide = b.suggest_time_step(impact_speed=speed, features=features)
    dt = guide.suggested / 4.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = b.build(device, dt=dt, features=features, time_step_check="off")
    e0 = sim.energies()["kinetic"]
    sim.step(int((4.0 * gap / speed + 4.0 * guide.contact_time) / dt))
    return sim.energies()["kinetic"] / e0, sim.angular_velocities()[:, 2] / np.array([spin, -spin])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--levels", default="2,3", help="icosphere levels (2: 162 nodes, 3: 642)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--out", default="benchmarks/results/accuracy")
    args = p.parse_args(argv)
    quiet_warp()
    dev = resolve_device(args.device)
    rows = []
    for level in [int(x) for x in args.levels.split(",")]:
        for model in MODELS:
            runs = [impact(level, model, seed, dev) for seed in range(args.seeds)]
            rows.append({"nodes": 10 * 4**level + 2, "model": model, "kinetic_ratio": [float(r[0]) for r in runs],
                         "spin_ratio": [r[1].tolist() for r in runs]})
            print(rows[-1], flush=True)
    import warp as wp

    from sdfdem.io.metrics import platform_info

    result = {"command": "python -m benchmarks.spin_impacts " + " ".join(sys.argv[1:] if argv is None else argv),
              "platform": platform_info(dev), "warp": wp.__version__, "rows": rows}
    os.makedirs(args.out, exist_ok=True)
    tag = "cuda" if dev.is_cuda else "cpu"
    with open(os.path.join(args.out, f"spin_impacts_{tag}.json"), "w") as f:
        json.dump(result, f, indent=1)
    lines = [f"Elastic counter-rotating impacts ({result['command']}; {result['platform']['cpu']}, "
             f"{result['platform']['cpu_count']} cores, Warp {result['warp']})", "",
             "| nodes | model | KE after / before, per seed | largest gain |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['nodes']} | {r['model']} | " + ", ".join(f"{k:.4f}" for k in r["kinetic_ratio"])
                     + f" | {max(r['kinetic_ratio']) - 1.0:+.4f} |")
    with open(os.path.join(args.out, f"spin_impacts_{tag}.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
