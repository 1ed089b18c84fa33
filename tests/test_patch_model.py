"""The patch contact model (``Features(contact_model="patch")``): the force of a contact is the gradient of
its overlap energy ``c E* T / sqrt(Q)``, Q and T the moments of its points' depths over their areas. Held to
Hertz over node counts for sphere pairs and a sphere on a plane, to its flat-face stiffness and to rest
for a cube on its face at the suggested dt (where the area model is unstable), to the input restitution,
to rolling on an incline, and to the energy of elastic impacts."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import trimesh

from benchmarks.restitution import rebound_ratio
from sdfdem import Features, InputError, Material, SceneBuilder, Shape
from sdfdem.app.runner import run_scene
from sdfdem.app.scene import option_defaults
from sdfdem.scenes import get_scene
from sdfdem.stability import PATCH_FLAT

PATCH = Features(contact_model="patch")


@functools.cache  # a run is deterministic on the CPU: the tests share them
def impact(level, against, seed):
    """The collision scene's Hertz impact (R = 3.64 cm, 0.08 m/s, e = 1) under the patch model."""
    scene = get_scene("collision")
    opts = option_defaults(scene, shape="sphere", orientation="random", seed=seed, subdivisions=level,
                           sample_every=1, contact_model="patch", reduction="sum", against=against)
    return run_scene(scene, opts, device="cpu", progress=False)


def hertz_error(m):
    return max(abs(m["max_force_over_hertz"] - 1.0), abs(m["contact_time_over_hertz"] - 1.0))


@pytest.mark.parametrize("against", ["particle", "plane"])
def test_patch_model_converges_to_hertz_as_nodes_are_refined(against):
    """Worst of two orientations: the error of the largest force and of the contact time falls from 162 to
    642 to 10,242 nodes, to within 6 %, 2 % and 1 % of Hertz, and the elastic impact keeps its kinetic energy.
    (Measured: pair 5.0 / 1.1 / 0.78 %, plane 1.7 / 0.84 / 0.19 %; the 64-cell SDF sets the floor.)"""
    errors = {level: max(hertz_error(impact(level, against, seed)) for seed in (0, 1)) for level in (2, 3, 5)}
    assert errors[5] < errors[3] < errors[2], errors
    assert errors[2] < 0.06 and errors[3] < 0.02 and errors[5] < 0.01, errors
    for level in (3, 5):
        for seed in (0, 1):
            assert impact(level, against, seed)["kinetic_ratio"] == pytest.approx(1.0, abs=1e-2)
    assert impact(5, against, 0)["kinetic_ratio"] == pytest.approx(1.0, abs=1e-3)


def test_patch_model_is_within_2_percent_of_hertz_on_a_plane_at_10242_nodes():
    errors = [hertz_error(impact(5, "plane", seed)) for seed in range(4)]
    assert max(errors) < 0.02, errors


def test_a_spheres_smooth_offset_turns_its_polyhedral_sdf_into_the_spheres():
    """``Shape.smooth_offset``: near a 162-node sphere's surface its SDF less the offset is the distance to
    the sphere within 0.2 % of R (0.08 % measured), where its polyhedron's SDF is up to 1.8 % off."""
    r = 0.0364
    shape = Shape.icosphere(r, subdivisions=2, cells_across=64)
    grid = shape.sdf()
    axes = [grid.origin[k] + grid.dx * np.arange(grid.values.shape[k]) for k in range(3)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    exact = np.sqrt(x * x + y * y + z * z) - r
    near = np.abs(exact) < 2.0 * grid.dx
    assert np.max(np.abs(grid.values[near] - exact[near])) > 0.015 * r
    assert np.max(np.abs((grid.values - shape.smooth_offset())[near] - exact[near])) < 2e-3 * r


def test_patch_model_meets_a_mesh_wall_as_a_plane_at_642_nodes():
    """The collision scene's sphere on a mesh wall (an open square sampled both ways), 642 nodes, two
    orientations: within 3 % of Hertz in force and contact time (1.6 % / 2.0 % measured over four; the wall's
    own nodes read the particle's smooth surface, without which it was 3.8 % / 11 %)."""
    errors = [hertz_error(impact(3, "mesh", seed)) for seed in (0, 1)]
    assert max(errors) < 0.03, errors


def test_patch_model_is_within_2_percent_of_hertz_for_a_pair_at_10242_nodes():
    errors = [hertz_error(impact(5, "particle", seed)) for seed in range(4)]
    assert max(errors) < 0.02, errors


def flat_cube(subdivisions, youngs=1e7, g=9.81):
    side = 0.01
    mesh = trimesh.creation.box(extents=(side, side, side))
    for _ in range(subdivisions):  # flat subdivision: the new vertices lie on the faces
        mesh = mesh.subdivide()
    shape = Shape.from_trimesh(mesh, name="cube", cells_across=16)
    b = SceneBuilder(gravity=(0.0, 0.0, -g))
    mat = Material(2000.0, youngs, 0.2, restitution=0.3, friction=0.5)
    b.add_particle(shape, mat, position=(0.0, 0.0, 0.5 * side + 1e-5))
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mat)
    return b, shape


@pytest.mark.parametrize("subdivisions", [0, 2, 3])  # 8, 98, 386 nodes
def test_a_cube_rests_on_its_face_at_the_suggested_time_step(subdivisions):
    """The floor carries m g within 1e-4 (mean over 1,000 steps: each step's reading jitters by about 1e-3,
    the float32 resolution of a 0.2 um overlap of a 1 cm body) and the cube neither drifts nor turns."""
    b, _ = flat_cube(subdivisions)
    dt = b.suggest_time_step(features=PATCH).suggested
    sim = b.build("cpu", dt=dt, features=PATCH)
    sim.step(int(0.3 / dt))
    x0, q0 = sim.positions()[0].copy(), sim.orientations()[0].copy()
    mg = float(sim.masses()[0] * 9.81)
    loads = []
    for _ in range(1000):
        sim.step(1)
        loads.append(-float(sim.wall_reactions()[0, 2]))
    assert np.mean(loads) / mg == pytest.approx(1.0, abs=1e-4)
    assert np.max(np.abs(np.array(loads) / mg - 1.0)) < 0.01
    assert np.linalg.norm(sim.positions()[0] - x0) < 1e-8
    assert abs(abs(float(np.dot(sim.orientations()[0], q0))) - 1.0) < 1e-9


def test_a_face_on_a_plane_is_a_spring_of_the_faces_area():
    """Stiffness of a cube's face pressed on the plane (98 nodes, its edge and corner nodes counting the
    share of their cells on the face): ``PATCH_FLAT E* sqrt(A)`` of the face's area A, a load-independent
    spring (measured from the rest overlap under two loads). By construction 13 % below the rigid flat
    punch's 2 E* sqrt(A / pi)."""
    heights = {}
    for g in (9.81, 4 * 9.81):
        b, shape = flat_cube(2, g=g)
        dt = b.suggest_time_step(features=PATCH).suggested
        sim = b.build("cpu", dt=dt, features=PATCH)
        sim.step(int(0.3 / dt))
        heights[g] = (float(sim.positions()[0, 2]), float(sim.masses()[0]))
    (z1, m), (z4, _) = heights[9.81], heights[4 * 9.81]
    mat = Material(2000.0, 1e7, 0.2)
    e_star = 1.0 / (2.0 * (1.0 - mat.poisson_ratio**2) / mat.youngs_modulus)
    stiffness = 3.0 * m * 9.81 / (z1 - z4)
    assert stiffness == pytest.approx(PATCH_FLAT * e_star * 0.01, rel=0.02)


def test_the_guidance_shortens_the_time_step_for_flat_faces_under_the_patch_model():
    b, _ = flat_cube(0)
    node = b.suggest_time_step(features=Features(contact_model="node"))
    patch = b.suggest_time_step(features=PATCH)
    assert math.isinf(node.flat_contact_time)
    assert patch.suggested == pytest.approx(patch.flat_contact_time / 10.0)
    assert patch.suggested < node.suggested
    # the limit is the face's, not the mesh's: a cube subdivided to 386 nodes keeps its 1 cm^2 face
    b, shape = flat_cube(3)
    assert shape.largest_flat_area == pytest.approx(1e-4, rel=1e-6)
    assert b.suggest_time_step(features=PATCH).suggested == pytest.approx(patch.suggested, rel=1e-9)
    # a sphere's mesh has no flat face: its cells lie on its paraboloids, its contacts are Hertzian
    ball = Shape.icosphere(0.005, subdivisions=2, cells_across=16)
    assert ball.largest_flat_area == 0.0
    b = SceneBuilder()
    b.add_particle(ball, Material(2000.0, 1e7, 0.2), (0.0, 0.0, 0.01))
    assert math.isinf(b.suggest_time_step(features=PATCH).flat_contact_time)


@functools.cache
def patch_rebound(level, e, against, material):
    return rebound_ratio(level, e, "patch", against, material, "pair", cells_across=32)


RESTITUTION_CASES = [(e, level, against) for e in (0.1, 0.5, 0.9) for level in (2, 3) for against in ("pair", "wall")]


@pytest.mark.parametrize("e, level, against", RESTITUTION_CASES)
def test_patch_model_rebounds_within_001_of_the_input_restitution(e, level, against):
    """The normal-model issue's target, at 162 and 642 nodes on 32-cell SDFs, pairs and walls: the dashpot's
    exponent is the loading curve's mean, ``n = F delta / U - 1`` from the overlap energy U (measured: pairs
    0.095 / 0.498 / 0.900 at 162 nodes, walls 0.091 / 0.493 / 0.899; a 162-node pair rebounded up to 0.016
    below e with its nodes as points)."""
    assert patch_rebound(level, e, against, "soft-slow") == pytest.approx(e, abs=0.01)


def test_patch_model_sphere_rolls_down_an_incline_at_its_rolling_acceleration():
    """2,562 nodes, mu = 0.5, e = 0.5: a = g sin(theta) m / (m + I / r^2) within 1 % (the normal-model
    issue's target; measured 0.12 % slow, 0.24 % with one flat cell per node, 2.1 % with the nodes as
    points, which hop over the node lattice's bumps)."""
    from tests.test_friction import rolling_run

    a, expected, _, _ = rolling_run(20.0, 0.5, PATCH)
    assert a == pytest.approx(expected, rel=0.01), f"a = {a:.5g} m/s^2 against {expected:.5g}"


@pytest.mark.parametrize("level", [2, 3])
def test_coarse_spheres_split_cells_roll_down_an_incline_at_five_sevenths_g_sin(level):
    """162 and 642 nodes, mu = 0.8, e = 0.5 (``benchmarks.contact_cases``' incline): the curved cells split
    3 x 3 on the sphere's paraboloid roll it at (5/7) g sin 20 deg within 1 % (measured 0.11 % and 0.06 %;
    with one flat cell per node 16.6 % and 2.5 % slow, over their bumps; the paper's rule 14.6 % and 8.1 %)."""
    from benchmarks.contact_cases import incline_rolling

    row = incline_rolling("cpu", level, "patch", 0.5)
    assert row["error_value"] < 0.01, row


def test_patch_model_refuses_averaging_and_node_dashpots():
    with pytest.raises(InputError, match="reduction='sum' or leave reduction unset"):
        Features(contact_model="patch", reduction="average")
    with pytest.raises(InputError, match="normal_damping='pair'"):
        Features(contact_model="patch", normal_damping="node", damping=True)
    with pytest.raises(InputError, match="friction_model='spring'"):
        Features(contact_model="patch", friction_model="regularised", friction=True)
    assert Features(contact_model="patch").reduction.value == "sum"


def test_the_patch_model_is_the_default_unless_a_choice_asks_for_the_papers_rule():
    assert Features().contact_model.value == "patch" and Features().reduction.value == "sum"
    for paper in ({"reduction": "average"}, {"reduction": "sum"}, {"normal_damping": "node"},
                  {"friction_model": "regularised"}):
        assert Features(**paper).contact_model.value == "node", paper
    assert Features(reduction="average").reduction.value == "average"
    assert Features(contact_model="node").reduction.value == "average"


@pytest.mark.parametrize("level, bound", [(2, 5e-4), (3, 5e-4)])
def test_patch_model_keeps_the_energy_of_counter_rotating_elastic_impacts(level, bound):
    """Frictionless elastic spheres spinning at +-200 rad/s meet head-on (three random orientations): the
    patch model's force is the gradient of an energy of the poses, the couple of each point's share
    included, so the kinetic energy after the impact is the energy before within 0.05 % at 162 and 642
    nodes (measured within 7e-5; without the share's couple +0.29 % and +0.03 %; the averaging rule gains
    7.4 % and 0.7 %, and the earlier patch law, a force scaled by the sampled patch area, 3.1 % and 0.25 %)."""
    from benchmarks.spin_impacts import impact as spin_impact

    for seed in range(3):
        ratio, _ = spin_impact(level, "patch", seed)
        assert ratio == pytest.approx(1.0, abs=bound), (seed, ratio)


def test_cells_are_flat_squares_on_faces_points_on_edges_and_follow_a_spheres_curvature():
    """``Shape.node_cells``: a subdivided cube's face nodes are flat cells (sag 0) of side sqrt(a), its edge
    and corner nodes points; an icosphere's every node a cell whose sag is kappa a / 12 with kappa = 1 / R
    within 1 % (the normal curvature along its edges; 0.4 % measured), its normal the radial direction
    (the osculating sphere of its ring of neighbours)."""
    _, cube = flat_cube(2)
    cells = cube.node_cells
    normals = cube.node_normals
    on_face = np.max(np.abs(normals), axis=1) > 1.0 - 1e-9  # a node normal along an axis: inside a face
    assert np.all(cells[on_face, 0] == pytest.approx(np.sqrt(cube.node_areas[on_face])))
    assert np.all(cells[on_face, 1] == 0.0)
    assert np.all(cells[~on_face] == 0.0) and (~on_face).sum() == 98 - 54
    for level in (2, 4):
        sphere = Shape.icosphere(0.005, subdivisions=level, cells_across=16)
        cells = sphere.node_cells
        assert np.all(cells[:, 0] > 0.0)
        ratio = cells[:, 1] / (sphere.node_areas / 0.005 / 12.0)
        assert np.median(ratio) == pytest.approx(1.0, abs=0.01)
        assert np.max(np.abs(ratio - 1.0)) < 0.01
        radial = sphere.nodes / np.linalg.norm(sphere.nodes, axis=1, keepdims=True)
        assert np.min(np.sum(sphere.node_normals * radial, axis=1)) > np.cos(np.radians(0.01))


def test_a_spheres_cells_roll_over_a_fifth_of_the_bumps_its_points_do():
    """A 2,562-node sphere resting on a plane, turned across a node spacing (7 angles, rotation off): its
    rest height varies by under 0.15 of its Hertz overlap with cells (0.058 measured over 21 angles in
    benchmarks.cell_bumps, 0.093 with one flat cell per node) and by over 0.3 with its nodes as points
    (0.457)."""
    from benchmarks.cell_bumps import R, rest_height

    shape = Shape.icosphere(R, subdivisions=4, cells_across=32)
    span = 2.0 * math.sqrt(float(np.mean(shape.node_areas))) / R
    bumps = {}
    for cells in (True, False):
        heights = [rest_height(shape, float(a), cells)[0] for a in np.linspace(0.0, span, 7)]
        bumps[cells] = float(np.ptp(heights))
    weight = rest_height(shape, 0.0, True)[1] * 9.81
    e_star = 1.0 / (2.0 * (1.0 - 0.25**2) / 1e7)
    hertz = (9.0 * weight**2 / (16.0 * e_star**2 * R)) ** (1.0 / 3.0)
    assert bumps[True] < 0.15 * hertz, bumps
    assert bumps[False] > 0.3 * hertz, bumps


@pytest.mark.parametrize("seed", [0, 3])
def test_a_coarse_spheres_cells_keep_the_energy_of_an_elastic_impact_on_a_plane(seed):
    """162 nodes, random orientation: the cells' tilt and share turn with the sphere, and the couple of
    their rates keeps the force the energy's gradient (kinetic energy kept within 0.1 %; measured 1.0000 over
    four seeds, from 1.0068 and 1.0178 for seeds 0 and 3 when the scene placed the sphere by its nodes and
    its cells started in contact)."""
    assert impact(2, "plane", seed)["kinetic_ratio"] == pytest.approx(1.0, abs=1e-3)


def test_a_spheres_cells_reach_its_smooth_surface_toward_a_wall_and_wall_support_says_how_far():
    """``Shape.wall_support(u, cells=True)``: a 162-node sphere's cells stand for its smooth surface, so
    toward a wall they reach the sphere within a flat cell's overshoot (about kappa w^2 / 24: 0.3 % of R for
    w = 0.28 R; up to 0.44 % measured) or its sag below a node that faces the wall (0.38 %), where its
    farthest node lies up to 4 % inside (between vertices). Set on a plane at its nodes' reach it starts with
    stored energy; at its cells' reach, with none."""
    from sdfdem.transforms import random_quaternion, rotate

    rng = np.random.default_rng(3)
    r = 0.01
    shape = Shape.icosphere(r, subdivisions=2, cells_across=32)
    for _ in range(8):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        assert shape.wall_support(u, cells=True) == pytest.approx(r, rel=6e-3)
    q = random_quaternion(rng)
    down = rotate(np.array([q[0], q[1], q[2], -q[3]]), np.array([[0.0, 0.0, -1.0]]))[0]  # world -z, body frame
    assert shape.wall_support(down) < shape.wall_support(down, cells=True)
    stored = {}
    for cells in (False, True):
        b = SceneBuilder()
        s = b.add_shape(shape)
        m = b.add_material(Material(1000.0, 1e7, 0.3, restitution=1.0))
        b.add_particle(s, m, position=(0.0, 0.0, shape.wall_support(down, cells=cells) + 1e-9), orientation=q)
        b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), m)
        sim = b.build(device="cpu", dt=1e-6, features=Features(contact_model="patch", track_energy=True))
        sim.step(1)
        stored[cells] = sim.energies()["elastic"]
    assert stored[False] > 0.0 and stored[True] == 0.0, stored
