"""Calibrate sliding and rolling friction against a heap's angle of repose, with GrainLearning.

    pip install ".[calibrate]"
    python examples/calibrate_repose.py --target 25 --samples 10 --iterations 3 --num-cpus 2

Each run is ``sdfdem run pile`` (a column of 266 glass-like beads released on a plate in a slot; the
angle is the triangle of the heap's cross-section, ``triangle_angle_deg``). GrainLearning's
iterative Bayesian filter picks each iteration's samples of (friction, rolling_friction); the sweep
runner runs them as Ray tasks. Rerunning the same command resumes: finished runs are skipped.

The target is the angle measured by the same procedure (same slot, plate and fill). One angle
constrains a curve in the (friction, rolling_friction) plane, not a point: the result's spread
along that curve is what this single measurement leaves open; fix one parameter from another test
(an inclined-plane sliding test for the friction) to pin the other.

A heap's angle scatters between placements of the same beads (the pile's ``seed``): ``--seeds K`` runs every
sample K times and hands the filter the mean, and ``--noise DEG`` (that scatter's standard deviation) keeps the
likelihood from narrowing below the mean's noise, so the posterior cannot settle on one lucky run.

On a GPU, ``--device cuda --worlds-per-task auto`` steps each iteration's runs as the worlds of one
simulator (the pile's 266 beads leave a GPU idle alone).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--target", type=float, default=25.0, help="measured angle of repose [deg]")
    p.add_argument("--samples", type=int, default=10, help="runs per iteration")
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance")
    p.add_argument("--address", default=None, help="a running Ray cluster")
    p.add_argument("--worlds-per-task", default="1",
                   help="runs per Ray task, stepped as one batch of worlds (a number, or auto: tens on a GPU)")
    p.add_argument("--friction", type=float, nargs=2, default=(0.1, 0.8), metavar=("LOW", "HIGH"))
    p.add_argument("--rolling-friction", type=float, nargs=2, default=(0.0, 0.15), metavar=("LOW", "HIGH"))
    p.add_argument("--fix-friction", type=float, default=None,
                   help="calibrate only the rolling friction, with this sliding friction")
    p.add_argument("--contact-model", default="patch", choices=["patch", "node"],
                   help="the pile's normal contact model (patch, the default; node, the paper's rule)")
    p.add_argument("--seeds", type=int, default=1,
                   help="runs per sample (pile seeds 0 .. K-1), their mean angle handed to the filter")
    p.add_argument("--noise", type=float, default=None,
                   help="the angle's standard deviation between seeds [deg]: the likelihood stays at least as wide "
                        "as the mean's noise")
    p.add_argument("--out", default="calibration/repose")
    p.add_argument("--report", default=None, help="also write the summary JSON and a plot here (a folder)")
    args = p.parse_args(argv)

    import warp as wp

    from sdfdem.calibration import calibrate
    from sdfdem.devices import resolve_device
    from sdfdem.io.metrics import platform_info

    parameters = {"rolling_friction": tuple(args.rolling_friction)}
    fixed = {"contact_model": args.contact_model}
    if args.fix_friction is None:
        parameters = {"friction": tuple(args.friction), **parameters}
    else:
        fixed["friction"] = args.fix_friction
    result = calibrate("pile", parameters, {"triangle_angle_deg": args.target}, out=args.out, fixed=fixed,
                       samples=args.samples, iterations=args.iterations, device=args.device,
                       num_cpus=args.num_cpus, address=args.address, seeds=args.seeds,
                       noise=None if args.noise is None else {"triangle_angle_deg": args.noise},
                       worlds_per_task=args.worlds_per_task if args.worlds_per_task == "auto" else
                       int(args.worlds_per_task))
    for name in result.parameters:
        print(f"{name}: {result.mean[name]:.4f} +- {result.std[name]:.4f} (most probable run: "
              f"{result.most_probable[name]:.4f})")
    print(f"most probable run's angle: {result.most_probable_metrics['triangle_angle_deg']:.2f} deg "
          f"(target {args.target}); {result.runs} runs over {result.iterations} iterations, {result.wall_s:.0f} s")
    if args.report:
        os.makedirs(args.report, exist_ok=True)
        summary = {"command": "python examples/calibrate_repose.py " + " ".join(argv or sys.argv[1:]),
                   "warp": wp.config.version, "platform": platform_info(resolve_device(args.device)),
                   **result.as_dict()}
        tag = ("rolling" if args.fix_friction is not None else "both") + \
              ("" if args.contact_model == "node" else f"_{args.contact_model}") + \
              ("" if args.seeds == 1 else f"_seeds{args.seeds}")
        with open(os.path.join(args.report, f"calibrate_repose_{tag}.json"), "w") as f:
            json.dump(summary, f, indent=1)
        plot(result, os.path.join(args.report, f"calibrate_repose_{tag}.png"))


def plot(result, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metric = next(iter(result.targets))
    target = result.targets[metric]
    names = result.parameters
    it = np.array([s["iteration"] for s in result.samples])
    angle = np.array([s["metrics"][metric] for s in result.samples])
    if len(names) == 2:
        x = np.array([s["parameters"][names[0]] for s in result.samples])
        y = np.array([s["parameters"][names[1]] for s in result.samples])
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        sc = axes[0].scatter(x, y, c=angle, cmap="viridis", s=20 + 25 * it, edgecolors="k", linewidths=0.4)
        fig.colorbar(sc, ax=axes[0], label=f"{metric} [deg]")
        axes[0].errorbar([result.mean[names[0]]], [result.mean[names[1]]], xerr=[result.std[names[0]]],
                         yerr=[result.std[names[1]]], color="r", capsize=3, label="posterior mean +- std")
        axes[0].set_xlabel(names[0])
        axes[0].set_ylabel(names[1])
        axes[0].legend(fontsize=8)
        axes[0].set_title("samples (larger: later iterations)", fontsize=9)
        ax = axes[1]
        xs = y
    else:
        fig, ax = plt.subplots(figsize=(5, 4))
        xs = np.array([s["parameters"][names[0]] for s in result.samples])
    ax.scatter(xs, angle, c=it, cmap="plasma", edgecolors="k", linewidths=0.4)
    ax.axhline(target, color="r", lw=1, label=f"target {target} deg")
    ax.set_xlabel(names[-1])
    ax.set_ylabel(f"{metric} [deg]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
