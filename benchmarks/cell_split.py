"""What splitting the patch model's curved cells against walls buys and costs (``Features(cell_split=N)``).

    python -m benchmarks.cell_split [--splits 1,2,3,4] [--out benchmarks/results/accuracy]

For each N: the collision scene's elastic Hertz impact of a sphere on a plane (R = 3.64 cm, 0.08 m/s, four
random orientations; worst force and contact-time error, as ``benchmarks.accuracy``) at 162 and 642 nodes;
the contact cases' sphere rolling down 20 deg at e = 0.5 (``benchmarks.contact_cases``; error against
(5/7) g sin 20 deg) at 162, 642 and 2,562 nodes; and the cost: the wall stage's time (eager, synchronised,
best of three) and the step's for 1,000 162-node spheres settled in a box under the patch model (200 steps
from the suite's lattice). Writes ``cell_split_<device>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import warp as wp

from sdfdem import Features
from sdfdem.devices import quiet_warp, resolve_device
from sdfdem.io.metrics import platform_info, write_json

from .accuracy import one_case
from .contact_cases import incline_rolling
from .suite import profile_stages
from .workloads import granular_pack

IMPACT_LEVELS = (2, 3)
INCLINE_LEVELS = (2, 3, 4)
SEEDS = 4


def impact_errors(device, level: int, split: int) -> dict:
    """Worst force and contact-time error over :data:`SEEDS` orientations of the plane impact."""
    runs = [one_case(device, "plane", "patch", level, 64, 2e-5, seed, cell_split=split) for seed in range(SEEDS)]
    return {"force_error": max(r["force_error"] for r in runs), "time_error": max(r["time_error"] for r in runs)}


def pack_cost(device, split: int, n: int = 1000) -> dict:
    """Wall-stage and step time [s] of ``n`` settled spheres under the patch model."""
    b = granular_pack(n, "sphere", spacing=1.001, jitter=0.0)
    sim = b.build(device, dt=5e-5, time_step_check="off", features=Features(contact_model="patch", cell_split=split))
    sim.step(200)
    wp.synchronize_device(sim.device)
    t0 = time.perf_counter()
    sim.step(50)
    wp.synchronize_device(sim.device)
    step_s = (time.perf_counter() - t0) / 50
    walls = min(profile_stages(sim, 20)["walls"] for _ in range(3))
    return {"particles": n, "step_s": step_s, "walls_s": walls}


def markdown(result: dict) -> str:
    lines = [f"## Split cells against walls, {result['platform'].get('cpu', result['device_name'])}, "
             f"Warp {result['warp']}", "", f"`{result['command']}`", "",
             "| N | plane impact, 162 nodes: F / t_c error | 642 nodes | rolling e = 0.5, 162 / 642 / 2,562 nodes "
             "| walls ms / step ms (1,000 spheres) |", "|---|---|---|---|---|"]
    for r in result["rows"]:
        imp = r["impact"]
        roll = " / ".join(f"{100 * r['rolling'][str(lv)]:.2f} %" for lv in INCLINE_LEVELS)
        lines.append(f"| {r['split']} | {100 * imp['2']['force_error']:.1f} % / {100 * imp['2']['time_error']:.1f} % | "
                     f"{100 * imp['3']['force_error']:.2f} % / {100 * imp['3']['time_error']:.2f} % | {roll} | "
                     f"{1e3 * r['cost']['walls_s']:.3f} / {1e3 * r['cost']['step_s']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--splits", default="1,2,3,4", help="values of Features.cell_split (comma-separated)")
    p.add_argument("--out", default="benchmarks/results/accuracy")
    args = p.parse_args(argv)
    quiet_warp()
    dev = resolve_device(args.device)
    rows = []
    for split in [int(k) for k in args.splits.split(",")]:
        row = {"split": split, "impact": {str(lv): impact_errors(dev, lv, split) for lv in IMPACT_LEVELS},
               "rolling": {str(lv): incline_rolling(dev, lv, "patch", 0.5, cell_split=split)["error_value"]
                           for lv in INCLINE_LEVELS},
               "cost": pack_cost(dev, split)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    result = {"device_name": dev.name, "platform": platform_info(dev), "warp": wp.config.version, "rows": rows,
              "command": "python -m benchmarks.cell_split " + " ".join(sys.argv[1:] if argv is None else argv)}
    name = "cell_split_" + ("cpu" if dev.is_cpu else "cuda")
    os.makedirs(args.out, exist_ok=True)
    write_json(os.path.join(args.out, f"{name}.json"), result)
    text = markdown(result)
    with open(os.path.join(args.out, f"{name}.md"), "w") as f:
        f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
