"""USD output: host memory while writing many frames of a large scene, and the cost of output.

    python -m benchmarks.usd_memory --device cpu --particles 100000 --frames 300 --every 2

A dilute gas of spheres (few contacts, so the step is cheap and the output dominates) is stepped
``frames * every`` steps twice: once without output, once writing a USD frame every ``every``
steps. The resident set size (VmRSS) is sampled after every frame; it must stay flat (chunks are
written and released), not grow with the number of frames. Results and a plot go to
``benchmarks/results/usd/``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
import warp as wp

from sdfdem import Features
from sdfdem.devices import quiet_warp
from sdfdem.io.metrics import platform_info, write_json
from sdfdem.io.plots import pyplot
from sdfdem.io.usd import UsdRecorder

from .workloads import granular_pack


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default=None)
    p.add_argument("--particles", type=int, default=100_000)
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--every", type=int, default=2)
    p.add_argument("--out", default="benchmarks/results/usd")
    args = p.parse_args(argv)
    quiet_warp()
    sim = granular_pack(args.particles, "sphere", gas=True, gravity=False, walls=False, cells_across=16).build(
        args.device, dt=5e-5, features=Features(contact_model="node"))
    sim.step(2)
    wp.synchronize_device(sim.device)
    steps = args.frames * args.every
    t0 = time.perf_counter()
    for _ in range(args.frames):
        sim.step(args.every)
    wp.synchronize_device(sim.device)
    plain_s = time.perf_counter() - t0
    rss = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "gas.usd")
        t1 = time.perf_counter()
        with UsdRecorder(path, sim, every_steps=args.every) as rec:
            for _ in range(args.frames):
                rec.record()
                rss.append(rss_mib())
                sim.step(args.every)
        wp.synchronize_device(sim.device)
        output_s = time.perf_counter() - t1
        size = sum(os.path.getsize(os.path.join(dp, f)) for dp, _, fs in os.walk(tmp) for f in fs)
        chunks = rec.frames_per_chunk
    rss = np.array(rss)
    half = len(rss) // 2
    result = {
        "device_name": sim.device.name, "platform": platform_info(sim.device), "warp": wp.config.version,
        "particles": args.particles, "frames": args.frames, "every_steps": args.every,
        "frames_per_chunk": chunks, "stage_bytes": size,
        "step_time_s": plain_s / steps, "step_plus_output_time_s": output_s / steps,
        "output_cost_fraction_of_step": (output_s - plain_s) / plain_s,
        "rss_mib": rss, "rss_first_half_max": float(rss[:half].max()), "rss_second_half_max": float(rss[half:].max()),
        "rss_growth_mib": float(rss[half:].max() - rss[:half].max()),
        "command": "python -m benchmarks.usd_memory " + " ".join(sys.argv[1:] if argv is None else argv),
    }
    os.makedirs(args.out, exist_ok=True)
    tag = "cpu" if sim.device.is_cpu else "cuda"
    tag = f"{tag}_every{args.every}"
    write_json(os.path.join(args.out, f"usd_memory_{tag}.json"), result)
    try:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
        ax.plot(np.arange(len(rss)), rss)
        ax.set_xlabel("frames written")
        ax.set_ylabel("resident memory [MiB]")
        ax.set_title(f"USD output, {args.particles} particles, {chunks} frames per chunk ({sim.device.name})",
                     fontsize=8)
        ax.set_ylim(0, rss.max() * 1.1)
        fig.tight_layout()
        fig.savefig(os.path.join(args.out, f"usd_memory_{tag}.png"))
    except ImportError:
        pass
    print({k: v for k, v in result.items() if k != "rss_mib"})


if __name__ == "__main__":
    main()
