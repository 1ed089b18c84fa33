"""Particles against plane walls: coming to rest under gravity, and restitution."""

import math

import numpy as np
import pytest
from reference import hertz_damped_restitution

from sdfdem import Features, Material, SceneBuilder, Shape
from sdfdem.materials import damping_ratio
from sdfdem.transforms import quat_from_axis_angle, quat_from_euler_deg, rotate


def face_down(shape: Shape) -> np.ndarray:
    """Orientation that turns the shape's first face to point straight down (-z)."""
    v = shape.vertices[shape.faces[0]]
    n = np.cross(v[1] - v[0], v[2] - v[0])
    n /= np.linalg.norm(n)
    axis = np.cross(n, [0.0, 0.0, -1.0])
    angle = math.atan2(np.linalg.norm(axis), np.dot(n, [0.0, 0.0, -1.0]))
    return quat_from_axis_angle(axis if np.linalg.norm(axis) > 1e-12 else [1.0, 0.0, 0.0], angle)


def drop(shape, orientation, device, *, height=0.002, restitution=0.5, friction=0.5, dt=1e-5, reduction="average",
         damping="pair"):
    mat = Material(2000.0, 1e7, 0.2, restitution=restitution, friction=friction)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    bottom = -rotate(orientation, shape.vertices)[:, 2].min()
    b.add_particle(shape, mat, position=(0.0, 0.0, bottom + height), orientation=orientation)
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mat, name="floor")
    return b.build(device, dt=dt, features=Features(reduction=reduction, normal_damping=damping))


AVERAGING_LIMIT_CYCLE = (
    "with the paper's averaging rule (eq. 20) the pair force jumps when a contact point appears or "
    "disappears (mean of 2 -> mean of 3); a sphere rocking on a face over one edge gains energy at each "
    "switch and keeps rocking (a limit cycle, KE ~1e-7 J here) instead of settling under the paper's "
    "per-point dashpots; the summing rule has no such jump and settles, and the pair dashpot (spread over "
    "the points by their stiffness) damps the rocking faster than the switches feed it"
)


@pytest.mark.parametrize(
    "kind,reduction,restitution,seconds,damping",
    [
        ("box", "average", 0.5, 0.4, "pair"),
        ("box", "sum", 0.5, 0.4, "pair"),
        ("box", "average", 0.5, 0.4, "node"),
        ("sphere", "sum", 0.3, 1.2, "pair"),  # the rocking of a faceted sphere on its face damps slowly
        ("sphere", "sum", 0.3, 1.2, "node"),
        pytest.param("sphere", "average", 0.3, 1.2, "pair", marks=pytest.mark.xfail(
            reason="the pair dashpot settles it (kinetic energy < 1e-8 m g R) but the floor's tangential reaction "
            "still swings at 1.3e-3 m g, above the 1e-3 m g asked: the averaged force's jumps keep a small "
            "rocking")),
        pytest.param("sphere", "average", 0.3, 1.2, "node", marks=pytest.mark.xfail(reason=AVERAGING_LIMIT_CYCLE)),
    ],
)
def test_dropped_particle_comes_to_rest_on_the_floor_with_normal_force_mg(kind, reduction, restitution, seconds,
                                                                          damping, device):
    if kind == "sphere":
        shape = Shape.icosphere(0.01, cells_across=32)
        q = face_down(shape)
    else:
        shape = Shape.box(0.02, 0.015, 0.01, cells_across=32)
        q = quat_from_euler_deg(x=20.0, y=10.0)  # lands on an edge, tips over, settles flat
    dt = 2e-5
    sim = drop(shape, q, device, restitution=restitution, dt=dt, reduction=reduction, damping=damping)
    mg = sim.masses()[0] * 9.81
    assert sim.model.features.friction and sim.model.features.damping
    sim.step(int(round(seconds / dt)))
    e = sim.energies()
    assert e["kinetic"] < 1e-8 * mg * shape.bounding_radius, "at rest"
    reaction = sim.wall_reactions()[0]
    assert reaction[2] == pytest.approx(-mg, rel=1e-3), "the floor carries the weight"
    assert np.linalg.norm(reaction[:2]) < 1e-3 * mg
    z_rest = sim.positions()[0, 2]
    sim.step(2500)
    assert abs(sim.positions()[0, 2] - z_rest) < 1e-5 * shape.bounding_radius, "and stays there"
    # resting on a face: the lowest vertices sit just below the floor plane (Hertz overlap)
    low = rotate(sim.orientations()[0], shape.vertices)[:, 2] + sim.positions()[0, 2]
    assert -1e-4 < low.min() < 0.0


@pytest.mark.parametrize("restitution", [0.3, 0.5, 0.8])
def test_restitution_on_a_plane_matches_the_damped_hertz_model(restitution, device):
    """A sphere hits the plane head-on (no gravity); rebound speed / impact speed must equal the
    restitution of the 1-D Hertz + viscous model (computed independently), which is the input e. The paper's
    rule, whose single touching node is that model (the patch model's restitution: tests/test_patch_model.py)."""
    shape = Shape.icosphere(0.01, cells_across=32)  # vertex-down: a single node touches
    mat = Material(2000.0, 1e7, 0.2, restitution=restitution, friction=0.0)
    b = SceneBuilder()
    b.add_particle(shape, mat, position=(0.0, 0.0, 0.0105), velocity=(0.0, 0.0, -0.5))
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mat)
    sim = b.build(device, dt=1e-6, features=Features(contact_model="node", track_max_depth=True))
    sim.step(5000)
    v = sim.velocities()[0]
    measured = v[2] / 0.5
    expected = hertz_damped_restitution(damping_ratio(restitution))
    assert expected == pytest.approx(restitution, abs=1e-4)  # the model's restitution is its input
    assert measured == pytest.approx(expected, abs=0.005)
    assert np.linalg.norm(v[:2]) < 1e-6 and np.linalg.norm(sim.angular_velocities()[0]) < 1e-6
    assert sim.max_depth() > 0.0


def test_box_wall_carries_a_creeping_particle_and_can_be_removed(device):
    """A tilted plate (box wall) carries a box particle. Regularised Coulomb friction (eq. 17) has no
    true static friction: below the friction angle the particle creeps down the slope at the speed
    where mu N (v/v_eps)(2 - v/v_eps) = m g sin(theta), i.e. v = v_eps (1 - sqrt(1 - tan(theta)/mu)).
    Removed (a gate), the plate lets the particle fall to the floor."""
    shape = Shape.box(0.02, 0.02, 0.01, cells_across=16)
    mu, theta, v_eps = 0.8, np.radians(10.0), 1e-3
    mat = Material(2000.0, 1e7, 0.2, restitution=0.3, friction=mu)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    tilt = quat_from_euler_deg(y=np.degrees(theta))
    plate = b.add_box((0.0, 0.0, 0.05), (0.2, 0.1, 0.004), mat, orientation=tilt, name="plate")
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mat, name="floor")
    up = rotate(tilt, [0.0, 0.0, 1.0])
    b.add_particle(shape, mat, position=np.array([0.0, 0.0, 0.05]) + up * (0.002 + 0.005 + 0.0002), orientation=tilt)
    sim = b.build(device, dt=2e-5, friction_speed=v_eps, features=Features(friction_model="regularised"))
    sim.step(10000)  # 0.2 s: lands, settles, creeps at a steady speed
    x0 = sim.positions()[0]
    sim.step(5000)
    x1 = sim.positions()[0]
    mg = sim.masses()[0] * 9.81
    assert np.allclose(sim.wall_reactions()[plate], [0.0, 0.0, -mg], atol=2e-3 * mg), "the plate carries the weight"
    creep = (x1 - x0) / (5000 * 2e-5)
    downslope = rotate(tilt, [1.0, 0.0, 0.0])
    expected = v_eps * (1.0 - np.sqrt(1.0 - np.tan(theta) / mu))
    assert np.dot(creep, downslope) == pytest.approx(expected, rel=0.02)
    assert np.linalg.norm(creep - np.dot(creep, downslope) * downslope) < 0.01 * expected, "along the slope"
    sim.set_wall_active("plate", False)
    sim.step(10000)
    assert sim.positions()[0, 2] < 0.006, "without the plate it falls to the floor"
    assert sim.wall_active().tolist() == [False, True]
