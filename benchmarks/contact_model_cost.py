"""What each normal contact model costs in a settled pack: stage times per step (eager, synchronised) of the
benchmarks' granular pack (``workloads.granular_pack``: particles on a jittered lattice in a box of planes,
settled under gravity first), for the paper's rule and for the patch model at each cell split.

    python -m benchmarks.contact_model_cost --device cpu --n 1000 --kind sphere ellipsoid --splits 1,3
"""

from __future__ import annotations

import argparse
import json
import platform

import warp as wp

from sdfdem import Features
from sdfdem.devices import quiet_warp

from .workloads import granular_pack


def measure(n: int, kind: str, model: str, split: int, device, settle: int, steps: int, dt: float = 2.5e-5) -> dict:
    feats = Features(contact_model=model, cell_split=split) if model == "patch" else Features(contact_model=model)
    sim = granular_pack(n, kind).build(device, dt=dt, features=feats)
    sim.step(settle)  # compiles, and lets the pack form
    wp.synchronize_device(sim.device)
    stages = sim.time_stages(steps)
    return {"n": n, "kind": kind, "model": model, "cell_split": split if model == "patch" else None,
            "device": sim.device.name, "warp": wp.config.version, "cpu": platform.processor() or platform.machine(),
            "pairs": sim.pair_count(), "contacts": sim.contact_count(),
            "ms_per_step": {k: round(1e3 * v, 4) for k, v in stages.items()},
            "total_ms": round(1e3 * sum(stages.values()), 4)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default=None)
    p.add_argument("--n", type=int, nargs="+", default=[1000])
    p.add_argument("--kind", nargs="+", default=["sphere", "ellipsoid"])
    p.add_argument("--splits", default="1,3", help="the patch model's cell splits to measure")
    p.add_argument("--settle", type=int, default=1000)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--out", default=None, help="also write the rows to this JSON-lines file")
    args = p.parse_args(argv)
    quiet_warp()
    rows = []
    for kind in args.kind:
        for n in args.n:
            runs = [("node", 1)] + [("patch", int(k)) for k in args.splits.split(",")]
            for model, split in runs:
                row = measure(n, kind, model, split, args.device, args.settle, args.steps)
                rows.append(row)
                print(json.dumps(row), flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in rows)


if __name__ == "__main__":
    main()
