"""Time to build a shape's grids: its SDF, then the patch model's smooth offset, normals and faceted share, then
the same again for a second shape made from the same mesh (the in-memory grid cache, where the tree has one).

    python -m benchmarks.shape_build [--device cpu] [--levels 2 3 4 5] [--out FILE.json]
    PYTHONPATH=OLD_TREE python -m benchmarks.shape_build ...   (a tree from benchmarks/make_old_tree.sh)

Only the public ``Shape`` API is used, so older trees run it as they are.
"""

from __future__ import annotations

import argparse
import time

import warp as wp

from sdfdem import Shape
from sdfdem.devices import quiet_warp, resolve_device
from sdfdem.io.metrics import platform_info, write_json


def build_times(level: int, device) -> dict:
    """Seconds to build an icosphere's grids at icosphere ``level``, first and again from the same mesh."""
    row = {"level": level}
    for tag in ("first", "again"):
        shape = Shape.icosphere(0.01, subdivisions=level)
        t0 = time.perf_counter()
        shape.sdf(device)
        t1 = time.perf_counter()
        shape.smooth_offset(device)
        shape.smooth_normals(device)
        shape.smooth_faceted_share(device)
        t2 = time.perf_counter()
        row.update({"nodes": shape.node_count, f"sdf_s_{tag}": t1 - t0, f"smooth_s_{tag}": t2 - t1})
    return row


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--levels", type=int, nargs="+", default=[2, 3, 4, 5])
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    quiet_warp()
    dev = resolve_device(args.device)
    Shape.icosphere(0.01, subdivisions=0).sdf(dev)  # kernels compiled and loaded before any timing
    rows = []
    for level in args.levels:
        row = build_times(level, dev)
        rows.append(row)
        print(f"icosphere level {level} ({row['nodes']} nodes): SDF {row['sdf_s_first']:.3f} s, smooth grids "
              f"{row['smooth_s_first']:.3f} s; the same mesh again: {row['sdf_s_again']:.3f} s, "
              f"{row['smooth_s_again']:.3f} s", flush=True)
    result = {"device_name": dev.name, "platform": platform_info(dev), "warp": wp.config.version, "rows": rows}
    if args.out:
        write_json(args.out, result)
    return result


if __name__ == "__main__":
    main()
