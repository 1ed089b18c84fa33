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
@pytest.mark.parametrize("subdivisions", [2, 3])
def test_stacked_boxes_rest_face_on_face(model, twist, subdivisions):
    """Boxes with nodes on their faces (5 x 5 and 9 x 9 a face) stay on each other at any twist: the upper one
    rests one height above the lower (within 0.5 % of it: the Hertz overlap), the floor carries both weights,
    all at rest. On a coarse SDF (16 cells across) the patch model once rested the upper box 0.2-0.4 mm high on
    cells tilted across the lower box's edges."""
    sim, flagged = stack(Shape.box(SIDE, SIDE, HEIGHT, subdivisions=subdivisions, cells_across=16), twist, model)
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


@pytest.mark.parametrize("gap", [1e-4, 2e-5, 0.0])
def test_a_face_over_another_boxs_edge_feels_nothing_before_it_touches(gap):
    """A box held ``gap`` above another, shifted so that its face hangs over two of the other's edges: no
    force until the faces touch (under the patch model a cell tilted against the blended normals across the
    lower box's edges once pushed the upper box up with 2.8 N at 0.1 mm, 70 times its weight, and 3 N
    sideways). Pressed 5 um into it, the pair pushes straight apart."""
    shape = Shape.box(SIDE, SIDE, HEIGHT, subdivisions=3, cells_across=16)
    forces = []
    for depth in (-gap, 5e-6):
        b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
        b.add_particle(shape, MAT, position=(0.0, 0.0, 0.0))
        b.add_particle(shape, MAT, position=(0.003, 0.002, HEIGHT - depth))
        sim = b.build("cpu", dt=1e-7, features=Features(contact_model="patch"), time_step_check="off")
        sim.step(1)
        forces.append(sim.forces()[1])
    if gap > 0.0:
        assert np.all(forces[0] == 0.0), "no force across the gap"
    else:  # touching: at most the force of a fraction of a micrometre
        assert np.linalg.norm(forces[0]) < 1e-3 * forces[1][2]
    # pressed: apart (sideways only the overlap area's rate with the shift, 3e-5 of it)
    assert forces[1][2] > 0.0 and np.linalg.norm(forces[1][:2]) < 1e-3 * forces[1][2]


@pytest.mark.parametrize("twist,x0", [(30.0, 0.016), (45.0, 0.02)])
def test_an_elastic_impact_across_a_box_edge_keeps_its_energy(twist, x0):
    """Frictionless and elastic, a box falls obliquely on another's face across its edge (9 x 9 nodes a face,
    16 SDF cells across: the lower box's edge blends its normals over a grid cell): the patch model lets go of
    its cells' tilt across the crease through a smooth scale, whose rate enters the force, so the impact keeps
    the kinetic energy within 1e-4 (measured 1.7e-5; without that rate, +17 %; with cells tilted against the
    blend, +0.1 % and contact 0.6 mm from the face)."""
    shape = Shape.box(SIDE, SIDE, HEIGHT, subdivisions=3, cells_across=16)
    elastic = Material(2000.0, 1e7, 0.2, restitution=1.0, friction=0.0)
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_particle(shape, elastic, position=(0.0, 0.0, 0.0))
    b.add_particle(shape, elastic, position=(x0, 0.002, HEIGHT + 1e-4), orientation=quat_from_euler_deg(z=twist),
                   velocity=(-0.02, 0.0, -0.02))
    sim = b.build("cpu", dt=5e-7, features=Features(contact_model="patch", track_energy=True, track_max_depth=True),
                  time_step_check="off")
    e0 = sim.energies()["total"]
    deepest = 0.0
    for _ in range(40):
        sim.step(500)
        deepest = max(deepest, sim.max_depth())
    assert sim.contact_count() == 0, "the impact is over"
    assert 0.0 < deepest < 2e-5, "a contact of micrometres, none across the gap"
    assert sim.energies()["kinetic"] == pytest.approx(e0, rel=1e-4)


def test_curved_parts_keep_their_tilt_and_a_rim_impact_keeps_its_energy():
    """A 642-node sphere flattened below a plane (a flat face, a creased rim, the rest curved): the grid marks
    the flat face faceted and the curved part not (the tilt is let go only across faceted creases), and an
    elastic frictionless impact of one's flat face on the other's rim keeps the kinetic energy within 1e-4
    (measured 1.7e-5, against 3.3e-4 when the cells tilted against the rim's blended normals)."""
    import trimesh

    from sdfdem.transforms import rotate

    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.005)
    v = mesh.vertices.copy()
    v[v[:, 2] < -0.002, 2] = -0.002
    shape = Shape.from_trimesh(trimesh.Trimesh(v, mesh.faces), name="flattened", cells_across=32)
    share = shape.smooth_faceted_share("cpu")
    surface = np.abs(shape.sdf("cpu").values) < shape.dx
    assert share[surface].max() == pytest.approx(1.0) and share[surface].min() == pytest.approx(0.0, abs=1e-6)
    elastic = Material(2000.0, 1e7, 0.2, restitution=1.0, friction=0.0)
    lower = quat_from_euler_deg(x=150.0)  # its flat face up, tilted 30 deg: its rim highest
    top = float(np.max(rotate(lower, shape.vertices)[:, 2]))
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_particle(shape, elastic, position=(0.0, 0.0, 0.0), orientation=lower)
    b.add_particle(shape, elastic, position=(0.0, 0.0005, top - float(np.min(shape.vertices[:, 2])) + 3e-4),
                   velocity=(0.0, 0.0, -0.5))
    sim = b.build("cpu", dt=2e-7, features=Features(contact_model="patch", track_energy=True, track_max_depth=True),
                  time_step_check="off")
    e0 = sim.energies()["total"]
    sim.step(20000)
    assert sim.contact_count() == 0 and sim.max_depth() > 1e-5, "it hit and came apart"
    assert sim.energies()["kinetic"] == pytest.approx(e0, rel=1e-4)


def test_a_coarse_mesh_is_subdivided_on_request_and_a_runaway_subdivision_is_refused():
    """``subdivisions=k`` cuts each triangle of any mesh into 4^k with its faces kept flat (the solid and its
    mass properties unchanged); a level that would pass the triangle limit is refused by name."""
    import trimesh

    from sdfdem import InputError

    mesh = trimesh.creation.box(extents=(SIDE, SIDE, HEIGHT))
    coarse, fine = Shape.from_trimesh(mesh, cells_across=16), Shape.from_trimesh(mesh, subdivisions=1, cells_across=16)
    assert (coarse.node_count, fine.node_count) == (8, 26) and len(fine.faces) == 4 * len(coarse.faces)
    assert fine.volume == pytest.approx(coarse.volume, rel=1e-12)
    assert np.allclose(fine.principal_inertia, coarse.principal_inertia, rtol=1e-9)
    assert coarse.flat_face_node_gap() > 1.0 and fine.flat_face_node_gap() == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(InputError, match="subdivisions"):
        Shape.from_trimesh(trimesh.creation.icosphere(subdivisions=4), subdivisions=5)


@pytest.mark.parametrize("table", ["mesh", "box"])
def test_a_slab_over_a_tables_edge_rests_on_it(table):
    """A slab (9 x 9 nodes a face) on a table, its centre 3 mm inside the table's edge, turned 30 deg so that
    its face hangs over the edge: it rests on the top at its height, the table carrying its weight, at rest.
    On a mesh table the patch model once tilted the cells beyond the edge against the direction from the edge
    (the solid mesh's distance gradient there), which threw the slab off the table within 0.2 s."""
    import trimesh

    shape = Shape.box(SIDE, SIDE, HEIGHT, subdivisions=3, cells_across=32)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    if table == "mesh":  # top face at z = 0, edge at x = 0.05
        b.add_mesh_wall(trimesh.creation.box((0.1, 0.1, 0.02)), MAT, position=(0.0, 0.0, -0.01), name="table")
    else:
        b.add_box((0.0, 0.0, -0.01), (0.1, 0.1, 0.02), MAT, name="table")
    b.add_particle(shape, MAT, position=(0.047, 0.0, 0.5 * HEIGHT + 3e-4), orientation=quat_from_euler_deg(z=30.0))
    sim = b.build("cpu", dt=2e-5, features=Features(contact_model="patch"))
    sim.step(15000)
    mg = sim.masses()[0] * 9.81
    # where it was put (the landing slips it 25 um), on the top at its half height (1 um of overlap)
    assert sim.positions()[0][:2] == pytest.approx([0.047, 0.0], abs=1e-4)
    assert sim.positions()[0][2] == pytest.approx(0.5 * HEIGHT, abs=5e-6)
    assert sim.wall_reactions()[0] == pytest.approx([0.0, 0.0, -mg], abs=2e-3 * mg)
    assert sim.energies()["kinetic"] < 1e-8 * mg * HEIGHT
