"""Face-to-face contact between flat-faced particles: a face needs nodes inside it, or two faces pressed
together pass through each other (the nodes of each lie on or outside the other's face). Shape.box cuts its
edges by default; a shape without nodes inside a flat face is flagged by the builder."""

import math
import warnings

import numpy as np
import pytest

from sdfdem import Features, Material, SceneBuilder, Shape
from sdfdem.shapes import SparseNodesWarning
from sdfdem.transforms import quat_from_euler_deg

SIDE, HEIGHT = 0.02, 0.01  # a square slab [m]
MAT = Material(2000.0, 1e7, 0.2, restitution=0.3, friction=0.5)


def stack(shape, twist_deg, model="node"):
    """Two slabs of ``shape`` on a floor, the upper one turned ``twist_deg`` about the vertical and shifted
    off centre, each dropped from 0.3 mm; 0.3 s of settling."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), MAT, name="floor")
    b.add_particle(shape, MAT, position=(0.0, 0.0, 0.5 * HEIGHT + 3e-4))
    b.add_particle(shape, MAT, position=(0.003, 0.002, 1.5 * HEIGHT + 8e-4),
                   orientation=quat_from_euler_deg(z=twist_deg))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = b.build("cpu", dt=2e-5, features=Features(contact_model=model))
    sim.step(15000)
    return sim, [w for w in caught if issubclass(w.category, SparseNodesWarning)]


def test_face_node_gap_of_the_built_in_shapes():
    """The centroid of an 8-node slab's 2 x 1 side face is sqrt(5) times as far from its nearest corner as
    from its edge; cut once, every face has a node at its centroid; the paper's icosahedron has its edge
    midpoints on each face's inscribed circle (ratio 1, not flagged); a sphere has no flat face."""
    assert Shape.box(SIDE, SIDE, HEIGHT, subdivisions=0).flat_face_node_gap() == pytest.approx(math.sqrt(5.0), rel=1e-9)
    assert Shape.box(SIDE, SIDE, HEIGHT, subdivisions=1).flat_face_node_gap() == pytest.approx(0.0, abs=1e-9)
    assert Shape.box(SIDE, SIDE, HEIGHT).node_count == 98
    assert Shape.paper_icosahedron(0.01).flat_face_node_gap(0.0) == pytest.approx(1.0, rel=1e-6)
    assert Shape.icosphere(0.01).flat_face_node_gap(0.0) == 0.0
    # a 42-node icosphere's triangles have their corners at twice the inscribed radius, but the
    # faces around turn by 18-22 deg: the body widens below each face and a turned copy's corners enter it
    coarse = Shape.icosphere(0.01, subdivisions=1)
    assert coarse.flat_face_node_gap(0.0) == pytest.approx(2.0, rel=1e-3) and coarse.flat_face_node_gap() == 0.0


@pytest.mark.parametrize("model", ["node", "patch"])
@pytest.mark.parametrize("twist", [0.0, 45.0])
def test_stacked_boxes_rest_face_on_face(model, twist):
    """The default box (5 x 5 nodes a face) stays on the other at any twist: the upper one rests one height
    above the lower (within 0.5 % of it: the Hertz overlap), the floor carries both weights, all at rest."""
    sim, flagged = stack(Shape.box(SIDE, SIDE, HEIGHT, cells_across=32), twist, model)
    assert not flagged
    z = sim.positions()[:, 2]
    assert abs((z[1] - z[0]) - HEIGHT) < 5e-3 * HEIGHT, "the upper box rests on the lower one"
    mg = sim.masses()[0] * 9.81
    assert sim.wall_reactions()[0][2] == pytest.approx(-2.0 * mg, rel=1e-3), "the floor carries both"
    assert sim.energies()["kinetic"] < 1e-8 * mg * HEIGHT


def test_corner_only_boxes_pass_through_each_other_and_are_flagged():
    """Two 8-node boxes, one turned 45 deg: each one's corners lie outside the other's face, no node
    touches, and the upper box falls through the lower to the floor. The builder says so by name."""
    sim, flagged = stack(Shape.box(SIDE, SIDE, HEIGHT, subdivisions=0, cells_across=32), 45.0)
    assert len(flagged) == 1 and "'box'" in str(flagged[0].message) and "subdivisions" in str(flagged[0].message)
    z = sim.positions()[:, 2]
    assert z[1] < z[0] + 0.5 * HEIGHT, "without nodes on the faces the faces pass through each other"


def test_one_corner_only_box_is_not_flagged():
    """A single 8-node box meets only walls (its corners are its support against a plane): no warning."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), MAT)
    b.add_particle(Shape.box(SIDE, SIDE, HEIGHT, subdivisions=0, cells_across=16), MAT, position=(0.0, 0.0, 0.006))
    b.add_particle(Shape.icosphere(0.005, cells_across=16), MAT, position=(0.0, 0.0, 0.03))
    with warnings.catch_warnings():
        warnings.simplefilter("error", SparseNodesWarning)
        sim = b.build("cpu", dt=2e-5)
    assert np.isfinite(sim.positions()).all()
