"""What the narrow phase's node clusters skip, and the stage times, in the Yade comparison's pack.

    python -m benchmarks.node_clusters [--device cpu] [--particles 1000] [--settle 2000] [--out FILE.json]

Settles ``benchmarks.peers``' ellipsoid pack (162 nodes, the same dt), then counts on the host, for
the candidate pairs whose bounding spheres overlap (both directions): the node clusters tested and
passing, the nodes tested in passing clusters, and those inside the other body's bounding sphere
(which are turned and sampled), against the nodes a per-node test would visit; and times each stage
(``Simulator.time_stages``). Prints one JSON object (and writes it to ``--out``).
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
import warp as wp

from sdfdem import Features
from sdfdem.devices import quiet_warp
from sdfdem.io.metrics import platform_info
from sdfdem.kernels.pipeline import NODE_CLUSTER
from sdfdem.transforms import quat_to_matrix

from .peers import ELLIPSOID, ellipsoid_workload


def cluster_counts(sim) -> dict:
    """Counts of the cluster and node tests of the pairs whose bounding spheres overlap (one shape)."""
    m, c = sim.model, sim.contacts
    x, q = sim.positions(), sim.orientations()
    slots, count, partner = c.neighbors_per_particle, c.pair_count.numpy(), c.partner.numpy()
    nodes = m.node_position.numpy().astype(np.float64)
    centres = m.node_cluster_centre.numpy().astype(np.float64)
    radii = m.node_cluster_radius.numpy().astype(np.float64)
    r = float(m.particle_radius.numpy()[0])
    rot = [quat_to_matrix(qi) for qi in q]
    out = {"pairs_near": 0, "clusters_tested": 0, "clusters_passing": 0, "nodes_tested": 0, "nodes_in_sphere": 0,
           "nodes_without_clusters": 0}
    for i in range(len(x)):
        for j in partner[i * slots: i * slots + count[i]]:
            if np.sum((x[j] - x[i]) ** 2) >= (2.0 * r) ** 2:
                continue
            out["pairs_near"] += 1
            for a, b in ((i, j), (j, i)):
                d_b = (x[b] - x[a]) @ rot[b]  # A's centre to B's, in B's frame
                passing = np.nonzero(np.linalg.norm(d_b + centres, axis=1) < r + radii)[0]
                out["clusters_tested"] += len(centres)
                out["clusters_passing"] += len(passing)
                tested = np.concatenate([np.arange(k * NODE_CLUSTER, min((k + 1) * NODE_CLUSTER, len(nodes)))
                                         for k in passing]) if len(passing) else np.zeros(0, dtype=int)
                out["nodes_tested"] += len(tested)
                out["nodes_in_sphere"] += int(np.sum(np.linalg.norm(d_b + nodes[tested], axis=1) < r))
                out["nodes_without_clusters"] += len(nodes)
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--particles", type=int, default=1000)
    p.add_argument("--settle", type=int, default=2000)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    quiet_warp()
    sim = ellipsoid_workload(args.particles, 2 * ELLIPSOID[0] / 48).build(args.device, dt=5e-5,
                                                                          time_step_check="off",
                                                                          features=Features(contact_model="node"))
    sim.step(args.settle)
    result = {"command": " ".join(["python -m benchmarks.node_clusters", *(argv or [])]),
              "platform": platform_info(sim.device), "warp": wp.config.version, "particles": args.particles,
              **cluster_counts(sim),
              "stage_ms": {k: 1e3 * v for k, v in sim.time_stages(100).items()}}
    print(json.dumps(result, indent=1))
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
