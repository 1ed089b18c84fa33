"""Contacts that remember: the spring law's static friction, sliding, rolling and rolling resistance
against their analytic answers, the law's load cycle, and its history across rebuilds and checkpoints.

The incline is a horizontal floor under gravity tilted by theta (the same mechanics, no slope wall).
"""

import math

import numpy as np
import pytest
import warp as wp

from sdfdem import Features, Material, SceneBuilder, Shape

G = 9.81


def incline(theta_deg, shape, mu, *, restitution=0.3, rolling_friction=0.0, friction_model="spring",
            height=None, velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0), tilt=True, youngs=1e7,
            floor="plane"):
    """One particle resting on the floor z = 0, gravity tilted by theta towards +x. ``floor``: "plane", or
    "mesh" for the top face of a solid mesh box (8 x 2 x 1 cm, x from -1 to 7 cm)."""
    t = math.radians(theta_deg)
    b = SceneBuilder(gravity=(G * math.sin(t), 0.0, -G * math.cos(t)) if tilt else (0.0, 0.0, -G))
    mat = Material(2000.0, youngs, 0.25, restitution=restitution, friction=mu, rolling_friction=rolling_friction)
    lowest = -float(shape.vertices[:, 2].min())
    b.add_particle(shape, mat, position=(0.0, 0.0, lowest if height is None else height), velocity=velocity,
                   angular_velocity=angular_velocity)
    if floor == "mesh":
        import trimesh

        b.add_mesh_wall(trimesh.creation.box(extents=(0.08, 0.02, 0.01)), mat, position=(0.03, 0.0, -0.005),
                        name="floor")
    else:
        b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mat, name="floor")
    return b, Features(friction_model=friction_model)


def cube():
    return Shape.box(0.01, 0.01, 0.01, cells_across=16)


def test_block_below_its_friction_angle_stays_put_and_the_regularised_law_creeps(device):
    """tan 20 deg = 0.36 < mu = 0.5: after settling the block moves less than 1e-7 m in 1 s."""
    b, features = incline(20.0, cube(), 0.5)
    sim = b.build(device, dt=1e-5, features=features)
    sim.step(10_000)  # 0.1 s: the contact settles
    x0 = sim.positions()[0]
    sim.step(100_000)  # 1 s
    drift = float(np.linalg.norm(sim.positions()[0] - x0))
    assert drift < 1e-7, f"the block crept {drift:.3g} m in 1 s under static friction"
    assert sim.contacts.wall_spring.numpy().any(), "the floor contact keeps a loaded spring"
    # the same block under the paper's regularised law (v_eps = 1 mm/s) creeps down the slope
    b, features = incline(20.0, cube(), 0.5, friction_model="regularised")
    sim = b.build(device, dt=1e-5, features=features)
    sim.step(10_000)
    x0 = sim.positions()[0]
    sim.step(20_000)
    assert sim.positions()[0][0] - x0[0] > 1e-6


@pytest.mark.parametrize("mu", [0.2, 0.5])
def test_block_above_its_friction_angle_slides_at_g_sin_minus_mu_cos(device, mu):
    theta = 35.0
    b, features = incline(theta, cube(), mu)
    sim = b.build(device, dt=1e-5, features=features)
    sim.step(5_000)
    v0, t0 = sim.velocities()[0][0], sim.time
    sim.step(20_000)
    a = (sim.velocities()[0][0] - v0) / (sim.time - t0)
    t = math.radians(theta)
    expected = G * (math.sin(t) - mu * math.cos(t))
    assert a == pytest.approx(expected, rel=2e-3), f"a = {a:.5g} m/s^2 against {expected:.5g}"


def rolling_run(theta, restitution, features=None, floor="plane"):
    """A 2,562-node sphere (r = 5 mm) on a slope of ``theta`` degrees with mu = 0.5 (``floor`` as
    :func:`incline`'s), 0.03 s to start rolling, then 0.1 s measured: (its acceleration down the slope, the
    rolling one of its own inertia ``g sin(theta) m / (m + I / r^2)``, the simulator, the centre's height r
    over the floor)."""
    shape = Shape.icosphere(0.005, subdivisions=4, cells_across=32)
    b, scene_features = incline(theta, shape, 0.5, restitution=restitution, floor=floor)
    sim = b.build("cpu", dt=1e-5, features=features or scene_features)
    sim.step(3_000)
    v0, t0 = sim.velocities()[0][0], sim.time
    sim.step(10_000)
    a = (sim.velocities()[0][0] - v0) / (sim.time - t0)
    m = sim.masses()[0]
    inertia = float(sim.model.particle_inertia.numpy()[0][1])
    r = -float(shape.vertices[:, 2].min())  # the centre's height over the floor
    return a, G * math.sin(math.radians(theta)) * m / (m + inertia / r**2), sim, r


def test_sphere_rolls_down_an_incline_at_five_sevenths_g_sin():
    """mu = 0.5 >= 2/7 tan 20 deg: rolling without slip, a = 5/7 g sin(theta) (a solid sphere; the
    polyhedron's own inertia gives its own factor m / (m + I / r^2), which is what is compared).
    2,562 nodes: coarser spheres hop from vertex to vertex at these speeds, as polyhedra do."""
    theta = 20.0
    a, expected, sim, r = rolling_run(theta, 0.9)
    assert expected == pytest.approx(5.0 / 7.0 * G * math.sin(math.radians(theta)), rel=0.01)
    assert a == pytest.approx(expected, rel=0.01), f"a = {a:.5g} m/s^2 against {expected:.5g}"
    w = sim.angular_velocities()[0][1]
    assert w * r == pytest.approx(sim.velocities()[0][0], rel=0.01), "it rolls without slipping"


def settled_sphere(mu_r, subdivisions=4):
    """A sphere resting on the floor, settled (its contact's oscillation damped out)."""
    shape = Shape.icosphere(0.005, subdivisions=subdivisions, cells_across=32)
    b, features = incline(0.0, shape, 0.5, restitution=0.9, rolling_friction=mu_r, tilt=False)
    sim = b.build("cpu", dt=1e-5, features=features)
    sim.step(10_000)
    return sim, -float(shape.vertices[:, 2].min())


def set_motion(sim, velocity, angular_velocity):
    """Give particle 0 a velocity and an angular velocity [rad/s] (world), its momentum to match."""
    inertia = sim.model.particle_inertia.numpy()[0].astype(np.float64)  # a sphere: isotropic
    sim.state.velocity.assign(np.array([velocity], dtype=np.float32))
    sim.state.angular_velocity.assign(np.array([angular_velocity], dtype=np.float32))
    sim.state.angular_momentum.assign(np.array([inertia * np.asarray(angular_velocity)], dtype=np.float32))


def test_rolling_resistance_stops_a_rolling_sphere_where_the_model_says():
    """A moment mu_r R F_n against rolling decelerates a rolling sphere at mu_r R r m g / (I + m r^2):
    it stops after v0^2 / (2 a); energy never grows on the way."""
    mu_r, v0 = 0.2, 0.05
    sim, r = settled_sphere(mu_r)
    assert sim.model.features.rolling
    set_motion(sim, (v0, 0.0, 0.0), (0.0, v0 / r, 0.0))
    m = sim.masses()[0]
    inertia = float(sim.model.particle_inertia.numpy()[0][1])
    radius = sim.model.shapes[0].bounding_radius  # R* of a sphere on a wall: its bounding radius
    decel = mu_r * radius * m * G * r / (inertia + m * r * r)
    stop = v0**2 / (2.0 * decel)
    x0 = sim.positions()[0][0]
    energy = [sim.energies()["total"]]
    for _ in range(10):
        sim.step(1_000)
        energy.append(sim.energies()["total"])
    travelled = sim.positions()[0][0] - x0
    assert abs(sim.velocities()[0][0]) < 0.01 * v0, "the sphere has stopped"
    assert travelled == pytest.approx(stop, rel=0.03), f"stopped after {travelled:.4g} m against {stop:.4g} m"
    assert max(energy[1:]) < energy[0], "no energy is gained"


def test_oblique_impact_in_the_sliding_regime_follows_coulomb():
    """Steep tangential speed (tan psi > 7/2 mu (1 + e)): the contact slides throughout, so the
    tangential impulse is mu times the normal one and the spin is the impulse's moment. A stiff
    material (1 GPa): the overlap, which shortens the lever of the impulse, stays under 1 % of r."""
    mu, vn, vt = 0.2, 0.5, 2.0
    shape = Shape.icosphere(0.005, subdivisions=3, cells_across=32)
    b, features = incline(0.0, shape, mu, restitution=0.5, height=0.0055, velocity=(vt, 0.0, -vn), tilt=False,
                          youngs=1e9)
    b.gravity = np.zeros(3)
    sim = b.build("cpu", dt=1e-6, features=features)
    m = sim.masses()[0]
    sim.step(3_000)
    v, w = sim.velocities()[0], sim.angular_velocities()[0]
    assert v[2] > 0.1, "it rebounded"
    j_n, j_t = m * (v[2] + vn), m * (vt - v[0])
    assert j_t == pytest.approx(mu * j_n, rel=0.01)
    inertia = float(sim.model.particle_inertia.numpy()[0][1])
    r = -float(shape.vertices[:, 2].min())
    assert inertia * w[1] == pytest.approx(j_t * r, rel=0.02)
    assert w[1] * r < v[0], "still slipping at release"


def test_oblique_impact_in_the_sticking_regime_stays_inside_the_cone():
    """Shallow tangential speed: the contact sticks, the tangential impulse stays below mu times the
    normal one, and the sphere leaves near rolling (no gain of energy)."""
    mu, vn, vt = 0.5, 0.5, 0.2
    shape = Shape.icosphere(0.005, subdivisions=3, cells_across=32)
    b, features = incline(0.0, shape, mu, restitution=0.5, height=0.0055, velocity=(vt, 0.0, -vn), tilt=False)
    b.gravity = np.zeros(3)
    sim = b.build("cpu", dt=2e-6, features=features)
    m = sim.masses()[0]
    e0 = sim.energies()["kinetic"]
    sim.step(4_000)
    v, w = sim.velocities()[0], sim.angular_velocities()[0]
    j_n, j_t = m * (v[2] + vn), m * (vt - v[0])
    assert 0.0 < j_t < mu * j_n
    r = -float(shape.vertices[:, 2].min())
    assert abs(v[0] - w[1] * r) < 0.25 * vt, "the contact point leaves nearly at rest (sticking)"
    assert sim.energies()["kinetic"] < e0


def test_tangential_load_cycle_stays_within_the_coulomb_limit_and_dissipates():
    """The spring law alone, driven through a displacement cycle larger than the slip distance: the
    force never exceeds mu F_n, reaches it, and the loop encloses positive work (dissipation)."""
    from sdfdem.kernels.contact_model import make_pair_law

    law = make_pair_law(False, False)

    @wp.kernel
    def cycle(v_t: wp.array(dtype=wp.vec3), f_el: float, k_n: float, dt: float, force_out: wp.array(dtype=wp.vec3)):
        spring = wp.vec3(0.0)
        for k in range(v_t.shape[0]):
            out = law(spring, wp.vec3(0.0), wp.vec3(0.0, 0.0, 1.0), v_t[k], wp.vec3(0.0), f_el, f_el, k_n, 0.0, 5.3e6,
                      2.1e6, 0.005, 1e-3, 1e-8, 0.0, 0.4, 0.0, dt)
            spring = out.spring
            force_out[k] = out.force

    # the slip distance mu F_n / k_t is 27 um here: a 100 um amplitude slides on both strokes
    steps, dt, amplitude = 4000, 1e-5, 1e-4
    phase = np.linspace(0.0, 2.0 * np.pi, steps, endpoint=False)
    speed = amplitude * 2.0 * np.pi / (steps * dt) * np.cos(phase)
    v = wp.array(np.stack([speed, np.zeros(steps), np.zeros(steps)], 1).astype(np.float32), dtype=wp.vec3,
                 device="cpu")
    forces = wp.zeros(steps, dtype=wp.vec3, device="cpu")
    f_n = 1.0
    hertz_depth = (0.75 * f_n / (5.3e6 * np.sqrt(0.005))) ** (2.0 / 3.0)
    k_n = 2.0 * 5.3e6 * np.sqrt(0.005 * hertz_depth)  # the normal stiffness at the Hertz depth of F_n
    wp.launch(cycle, dim=1, inputs=[v, f_n, k_n, dt], outputs=[forces], device="cpu")
    fx = forces.numpy()[:, 0]
    assert np.max(np.abs(fx)) <= 0.4 * f_n * (1 + 1e-6)
    assert np.max(np.abs(fx)) == pytest.approx(0.4 * f_n, rel=1e-6), "the cycle reaches gross sliding"
    work_on_spring = -float(np.sum(fx * speed * dt))  # work done by the driver over one cycle
    assert work_on_spring > 0.5 * 4 * 0.4 * f_n * amplitude, "a sliding loop dissipates about 4 mu F_n A"


def test_contact_history_survives_rebuilds_and_a_checkpoint_bit_for_bit(tmp_path):
    """A small pile under friction: the pair list is rebuilt as it settles, loaded springs are kept,
    and a run resumed from a checkpoint matches the uninterrupted one exactly (history included)."""
    from sdfdem.io.checkpoint import read_checkpoint, restore_checkpoint, save_checkpoint

    def pile():
        b = SceneBuilder(gravity=(0.0, 0.0, -G))
        ball = Shape.icosphere(0.004, subdivisions=1, cells_across=16)
        mat = Material(2000.0, 1e7, 0.25, restitution=0.3, friction=0.5, rolling_friction=0.05)
        rng = np.random.default_rng(0)
        pos = [(0.0085 * (k % 3) + rng.uniform(-5e-4, 5e-4), 0.0085 * (k // 3 % 3), 0.0045 + 0.0085 * (k // 9))
               for k in range(18)]
        b.add_particles(ball, mat, pos)
        b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mat, name="floor")
        return b.build("cpu", dt=2e-5, check_interval=50)

    sim = pile()
    sim.step(3_000)
    assert sim.pair_list_rebuilds > 1
    assert np.abs(sim.contacts.pair_spring.numpy()).max() > 0.0, "particle pairs carry springs"
    assert np.abs(sim.contacts.pair_rolling.numpy()).max() > 0.0, "and rolling moments"
    path = str(tmp_path / "pile.npz")
    save_checkpoint(path, sim)
    sim.step(1_500)
    resumed = pile()
    restore_checkpoint(resumed, read_checkpoint(path))
    resumed.step(1_500)
    assert np.array_equal(sim.positions(), resumed.positions())
    assert np.array_equal(sim.contacts.pair_spring.numpy(), resumed.contacts.pair_spring.numpy())
    assert np.array_equal(sim.contacts.wall_spring.numpy(), resumed.contacts.wall_spring.numpy())


def test_rolling_friction_needs_the_spring_law_and_rotation():
    from sdfdem import InputError

    b, _ = incline(0.0, cube(), 0.5, rolling_friction=0.1)
    with pytest.raises(InputError, match="friction_model='spring'"):
        b.build("cpu", dt=1e-5, features=Features(friction_model="regularised"))
    with pytest.raises(InputError, match="rotation"):
        b.build("cpu", dt=1e-5, features=Features(rotation=False))
    with pytest.raises(InputError, match="rolling_friction must be >= 0"):
        Material(2000.0, 1e7, 0.25, rolling_friction=-0.1)
