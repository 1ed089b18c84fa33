"""Error against cost: how accurate each setting is on problems with a known answer, and what it costs.

    python -m benchmarks.accuracy --device cpu [--quick] [--out benchmarks/results/accuracy]

Problems (Hertz theory with the bounding radius, e = 1, no gravity; random orientations, the
errors are the worst over ``--seeds`` of them, the ratios their mean):
``pair``: two equal spheres (R = 3.64 cm, the paper's material) meeting head-on at 0.08 m/s;
``plane``: one sphere hitting a plane at 0.08 m/s. Measured against Hertz: the contact time, the
largest contact force and the largest overlap (rel. errors), and the restitution (1 expected).

Sweeps: surface nodes (icosphere levels 2-6: 162 to 40962 nodes) for each contact model (the
paper's per-node Hertz averaged, the same summed, and the area-weighted pressure model); the SDF
spacing (cells across the sphere) and the time step for the area model. Each setting's cost is the
wall time of a step with sampling off, and the memory of its SDF grid. The recommended settings are
the cheapest whose contact-time and force errors are both within 5 % (and 1 %). Only the dense
grid sampler with software trilinear interpolation exists; ``wp.Volume`` and texture samplers are
not implemented, so they are not in the sweep.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import warp as wp

from sdfdem.devices import quiet_warp, resolve_device
from sdfdem.plotting import pyplot
from sdfdem.runner import run_scene
from sdfdem.scene import platform_info, option_defaults, write_json
from sdfdem.scenes import get_scene

MODELS = {"node-average (paper)": {"reduction": "average", "contact_model": "node"},
          "node-sum": {"reduction": "sum", "contact_model": "node"},
          "area": {"reduction": "sum", "contact_model": "area"}}


def case(device, problem, model, level, cells=64, dt=2e-5, seeds=4):
    runs = [one_case(device, problem, model, level, cells, dt, seed) for seed in range(seeds)]
    out = dict(runs[0])
    for key in ("force_error", "time_error", "overlap_error", "restitution_error"):
        out[key] = max(r[key] for r in runs)
    for key in ("force_ratio", "time_ratio", "step_s"):
        out[key] = float(np.mean([r[key] for r in runs]))
    out["seeds"] = seeds
    return out


def one_case(device, problem, model, level, cells, dt, seed):
    scene = get_scene("collision")
    opts = dict(shape="sphere", against=problem, orientation="random", seed=seed, subdivisions=level,
                cells_across=cells, dt=dt, sample_every=1, **MODELS[model])
    m = run_scene(scene, option_defaults(scene, **opts), device=device, progress=False)
    # the cost of a step in contact, without the scene's sampling: step to the middle of the contact
    sim = scene.build(option_defaults(scene, **opts), resolve_device(device))
    c = m["contact"]
    sim.step(max(1, int((c["start"] + 0.25 * c["duration"]) / dt)))
    wp.synchronize_device(sim.device)
    steps = max(20, int(0.5 * c["duration"] / dt))
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(sim.device)
    step_s = (time.perf_counter() - t0) / steps
    shape = sim.model.shapes[0]
    return {"problem": problem, "model": model, "level": level, "nodes": shape.node_count, "cells_across": cells,
            "dt": dt, "force_error": abs(m["max_force_over_hertz"] - 1.0),
            "time_error": abs(m["contact_time_over_hertz"] - 1.0),
            "overlap_error": abs(m["max_depth"] / m["hertz"]["max_overlap"] - 1.0),
            "restitution_error": abs(m["restitution"] - 1.0), "force_ratio": m["max_force_over_hertz"],
            "time_ratio": m["contact_time_over_hertz"], "step_s": step_s, "sdf_bytes": shape.sdf().nbytes}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default="cpu")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--out", default="benchmarks/results/accuracy")
    p.add_argument("--seeds", type=int, default=4, help="random orientations per setting")
    args = p.parse_args(argv)
    quiet_warp()
    dev = resolve_device(args.device)
    levels = [2, 3, 4] if args.quick else [2, 3, 4, 5, 6]
    rows = []
    for problem in ("pair", "plane"):
        for model in MODELS:
            for level in levels:
                rows.append(case(dev, problem, model, level, seeds=args.seeds))
                r = rows[-1]
                print(f"{problem} {model} L{level}: force {r['force_ratio']:.4f} time {r['time_ratio']:.4f} "
                      f"step {r['step_s'] * 1e3:.3f} ms", flush=True)
    fine = levels[-1]
    for cells in ([16, 32] if args.quick else [16, 32, 64, 128]):
        rows.append(case(dev, "pair", "area", fine, cells=cells, seeds=args.seeds))
    for dt in ([4e-5, 1e-5] if args.quick else [8e-5, 4e-5, 2e-5, 1e-5]):
        rows.append(case(dev, "pair", "area", fine, dt=dt, seeds=args.seeds))
    best = {}
    for tol in (0.05, 0.01):
        for problem in ("pair", "plane"):
            ok = [r for r in rows if r["problem"] == problem and r["force_error"] < tol and r["time_error"] < tol]
            best[f"{problem}_within_{tol:.0%}"] = min(ok, key=lambda r: r["step_s"]) if ok else None
    result = {"device_name": dev.name, "platform": platform_info(dev), "warp": wp.config.version, "quick": args.quick,
              "rows": rows, "recommended": best,
              "command": "python -m benchmarks.accuracy " + " ".join(sys.argv[1:] if argv is None else argv)}
    os.makedirs(args.out, exist_ok=True)
    tag = ("cpu" if dev.is_cpu else "cuda") + ("_quick" if args.quick else "")
    write_json(os.path.join(args.out, f"accuracy_{tag}.json"), result)
    with open(os.path.join(args.out, f"accuracy_{tag}.md"), "w") as f:
        f.write(markdown(result))
    _plot(result, os.path.join(args.out, f"accuracy_{tag}.png"))
    print(markdown(result))
    return result


def markdown(result) -> str:
    lines = [f"## Accuracy against cost, {result['device_name']} ({result['platform']['cpu']}), Warp {result['warp']}",
             "", "Ratios are means over the orientations, errors the worst of them.", "",
             "| problem | model | nodes | cells | dt [s] | F_max / Hertz | t_c / Hertz | worst F err | worst t_c err | "
             "worst overlap err | ms/step | SDF MB |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        lines.append(f"| {r['problem']} | {r['model']} | {r['nodes']} | {r['cells_across']} | {r['dt']:.0e} | "
                     f"{r['force_ratio']:.4f} | {r['time_ratio']:.4f} | {r['force_error']:.4f} | "
                     f"{r['time_error']:.4f} | {r['overlap_error']:.4f} | {r['step_s'] * 1e3:.3f} | "
                     f"{r['sdf_bytes'] / 2**20:.2f} |")
    lines += ["", "Cheapest settings within a tolerance on both contact time and maximum force:", ""]
    for key, r in result["recommended"].items():
        lines.append(f"- {key}: " + ("none in the sweep" if r is None else
                                      f"{r['model']}, {r['nodes']} nodes, {r['cells_across']} cells, dt {r['dt']:.0e} s "
                                      f"({r['step_s'] * 1e3:.3f} ms/step; force {r['force_ratio']:.4f}, "
                                      f"time {r['time_ratio']:.4f})"))
    return "\n".join(lines) + "\n"


def _plot(result, path):
    try:
        plt = pyplot()
    except ImportError:
        return
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=120)
    for ax, problem in zip(axes, ("pair", "plane")):
        for k, model in enumerate(MODELS):
            r = [x for x in result["rows"] if x["problem"] == problem and x["model"] == model
                 and x["cells_across"] == 64 and x["dt"] == 2e-5]
            r.sort(key=lambda x: x["nodes"])
            if not r:
                continue
            cost = [x["step_s"] * 1e3 for x in r]
            err = [max(x["force_error"], x["time_error"], 1e-5) for x in r]
            ax.loglog(cost, err, "o-", color=f"C{k}", label=model)
            for x, c, e in zip(r, cost, err):
                ax.annotate(str(x["nodes"]), (c, e), fontsize=6)
        ax.axhline(0.05, color="0.6", lw=0.8, ls="--")
        ax.axhline(0.01, color="0.6", lw=0.8, ls=":")
        ax.set_xlabel("wall time per step [ms]")
        ax.set_ylabel("max(|F_max/F_Hertz - 1|, |t_c/t_Hertz - 1|)")
        ax.set_title(f"{problem}: sphere R = 3.64 cm, 0.08 m/s ({result['device_name']})", fontsize=8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    main()
