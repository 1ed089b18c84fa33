"""Batched worlds against one run at a time: the paper's hopper (doors shut), K seeds in one simulator.

    python -m benchmarks.batch_throughput --device cuda [--worlds 1,8,64,256] [--scale 1.0] [--steps 2000]

For each K: K hoppers (seeds 0..K-1, the scene's own builder, doors shut) merged by
``sdfdem.batch.build_batch`` and stepped ``--steps`` steps after a settle of 1,000 steps (the particles
fall onto the plate); the throughput in particle-steps/s and in hopper runs per hour (a run is the
paper's 200,000 steps), against one hopper alone timed the same way in the same call (K separate runs
cost K times one). Writes ``benchmarks/results/batch/throughput_DEVICE.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import warp as wp

from sdfdem.app.scene import option_defaults
from sdfdem.batch import build_batch
from sdfdem.devices import quiet_warp, resolve_device
from sdfdem.io.metrics import platform_info
from sdfdem.scenes import get_scene

RUN_STEPS = 200_000  # the paper's hopper: 10 s at 5e-5 s


def timed(sim, settle: int, steps: int) -> float:
    sim.step(settle)
    wp.synchronize_device(sim.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(sim.device)
    return (time.perf_counter() - t0) / steps


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default=None)
    p.add_argument("--worlds", default="1,8,64,256")
    p.add_argument("--scale", type=float, default=1.0, help="the hopper's --scale (1: the paper's size)")
    p.add_argument("--sample", default="spheres")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--settle", type=int, default=1000)
    p.add_argument("--out", default="benchmarks/results/batch")
    args = p.parse_args(argv)
    quiet_warp()
    dev = resolve_device(args.device)
    hopper = get_scene("hopper")

    def builders(k):
        made = [hopper(option_defaults(hopper, sample=args.sample, scale=args.scale, seed=s)).make_builder()
                for s in range(k)]
        return [b for b, _ in made], made[0][1]

    rows = []
    for k in (int(x) for x in args.worlds.split(",")):
        bs, kw = builders(k)
        sim = build_batch(bs, dev, **kw)
        step_s = timed(sim, args.settle, args.steps)
        n = sim.model.particle_count
        rows.append({"worlds": k, "particles": n, "step_s": step_s, "particle_steps_per_s": n / step_s,
                     "runs_per_hour": 3600.0 * k / (step_s * RUN_STEPS)})
        print(f"K={k}: {step_s * 1e3:.3f} ms/step, {n / step_s:.3g} particle-steps/s, "
              f"{rows[-1]['runs_per_hour']:.1f} hopper runs/h", flush=True)
        one = next((r for r in rows if r["worlds"] == 1), None)
        for r in rows:
            r["throughput_over_one_at_a_time"] = r["runs_per_hour"] / one["runs_per_hour"] if one else None
        result = {"device": dev.alias, "device_name": dev.name, "platform": platform_info(dev),
                  "warp": wp.config.version, "sample": args.sample, "scale": args.scale, "steps": args.steps,
                  "command": "python -m benchmarks.batch_throughput " + " ".join(argv if argv is not None else
                                                                               sys.argv[1:]),
                  "rows": rows}
        os.makedirs(args.out, exist_ok=True)  # written after each K: a run cut short keeps what it measured
        with open(os.path.join(args.out, f"throughput_{dev.alias.split(':')[0]}.json"), "w") as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
