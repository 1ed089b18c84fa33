"""Yade level-set DEM workload, run inside Yade:
``yade -n -j1 -x yade_ellipsoids.py N SETTLE STEPS NODES SPACING OUT``.

N ellipsoids (superellipsoids with exponents 1: semi-axes 4.3, 3.467, 2.795 mm, AR 0.65, as the
sdfdem ellipsoid workload of benchmarks/peers.py) with NODES surface nodes and a level-set grid of
SPACING, unrotated, on a lattice of spacing 1.02 x (2a, 2b, 2c) in a box of walls, under gravity;
rho = 2000 kg/m^3, E = 0.01 GPa, nu = 0.2, mu = 0.2, dt = 5e-5 s. SETTLE steps are run first (the
pack settles into contact), then STEPS are timed. Writes the timing as JSON to OUT. Yade's contact: one point per pair (the deepest
node of the smaller body in the bigger one's level set), linear normal and Coulomb tangential
springs (Law2_ScGeom_FrictPhys_CundallStrack).
"""

import json
import math
import sys
import time

from yade import *  # noqa: F401,F403 (Yade's names)
from yade import utils

n, settle, steps, nodes, spacing, out = (int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]),
                                         float(sys.argv[5]), sys.argv[6])
a, b, c = 4.3e-3, 3.467e-3, 2.795e-3
mat = O.materials.append(FrictMat(young=1e7, poisson=0.2, density=2000.0, frictionAngle=math.atan(0.2)))
d = (2.04 * a, 2.04 * b, 2.04 * c)
side = int(math.ceil(n ** (1.0 / 3.0)))
t0 = time.time()
proto = None
count = 0
for k in range(side):
    for j in range(side):
        for i in range(side):
            if count == n:
                break
            center = ((i + 0.5) * d[0], (j + 0.5) * d[1], (k + 0.5) * d[2])
            if proto is None:  # one level set, shared by every body (as sdfdem shares one SDF per shape)
                body = utils.levelSetBody("superellipsoid", center=center, extents=(a, b, c), epsilons=(1.0, 1.0),
                                          spacing=spacing, nSurfNodes=nodes, material=mat)
                proto = body.shape
            else:
                body = Body(shape=proto, material=O.materials[mat], state=type(O.bodies[0].state)())
                body.state.pos = center
                body.state.mass = O.bodies[0].state.mass
                body.state.inertia = O.bodies[0].state.inertia
                body.aspherical = True
            O.bodies.append(body)
            count += 1
build_s = time.time() - t0
for axis in range(3):
    O.bodies.append(utils.wall(0.0, axis=axis, sense=1, material=mat))
    if axis < 2:
        O.bodies.append(utils.wall(side * d[axis], axis=axis, sense=-1, material=mat))
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_LevelSet_Aabb(), Bo1_Wall_Aabb()], verletDist=0),
    InteractionLoop([Ig2_LevelSet_LevelSet_ScGeom(), Ig2_Wall_LevelSet_ScGeom()], [Ip2_FrictMat_FrictMat_FrictPhys()],
                    [Law2_ScGeom_FrictPhys_CundallStrack()]),
    NewtonIntegrator(gravity=(0, 0, -9.81), damping=0.0),
]
O.dt = 5e-5
O.run(settle, True)  # the pack settles into contact
t1 = time.time()
O.run(steps, True)
run_s = time.time() - t1
contacts = sum(1 for i in O.interactions if i.isReal)
json.dump({"peer": "yade-levelset", "yade": version if "version" in dir() else None, "particles": n,
           "nodes": len(proto.surfNodes), "spacing": spacing, "steps": steps, "build_s": build_s, "run_s": run_s,
           "step_s": run_s / steps, "contacts": contacts, "threads": O.numThreads}, open(out, "w"))
print("done", run_s / steps)
