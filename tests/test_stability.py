"""Stiff and extreme cases: each states what must happen (tests of the engine's guards and limits).

The cases record their figures (dt used, energy change, deepest overlap, ...) with pytest's
``record_property``; ``python -m benchmarks.stability_table`` runs this file and tabulates them."""

import math
import warnings

import numpy as np
import pytest

from sdfdem import Features, InputError, Material, SceneBuilder, Shape, SimulationError
from sdfdem.stability import TimeStepWarning, rayleigh_time_step


def test_rayleigh_time_step_of_a_steel_sphere():
    steel = Material(7800.0, 2.1e11, 0.3)
    g = 2.1e11 / (2 * 1.3)
    expected = math.pi * 0.01 * math.sqrt(7800.0 / g) / (0.1631 * 0.3 + 0.8766)
    assert rayleigh_time_step(steel, 0.01) == pytest.approx(expected, rel=1e-12)
    assert 1.0e-5 < expected < 1.2e-5


def drop_scene(youngs, speed=0.5, radius=0.005, density=2500.0):
    mat = Material(density, youngs, 0.25, restitution=0.5, friction=0.3)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_particle(Shape.icosphere(radius, cells_across=24), mat, position=(0.0, 0.0, radius + 0.002),
                   velocity=(0.0, 0.0, -speed))
    b.add_plane((0, 0, 0), (0, 0, 1), mat)
    return b


@pytest.mark.parametrize("youngs", [1e7, 1e9, 2e11])
def test_stiff_materials_are_stable_with_the_suggested_time_step(youngs, device, record_property):
    b = drop_scene(youngs)
    dt = b.suggest_time_step().suggested
    sim = b.build(device, dt=dt, time_step_check="error", features=Features(track_max_depth=True))
    e0 = sim.energies()["total"]
    peak = e0
    for _ in range(20):
        sim.step(max(1, int(8e-3 / dt / 20)))  # 8 ms: the fall, the impact and the rebound
        peak = max(peak, sim.energies()["total"])
    record_property("dt_s", dt)
    record_property("energy_peak_over_start", peak / e0 - 1.0)
    record_property("max_depth_over_radius", sim.max_depth() / 0.005)
    assert np.all(np.isfinite(sim.positions()))
    assert peak <= e0 * (1 + 1e-3), "energy stays bounded (it can only be dissipated)"
    assert sim.velocities()[0, 2] > 0.0, "it has bounced"


@pytest.mark.parametrize("youngs", [1e7, 2e11])
def test_a_time_step_ten_times_too_large_is_refused_or_warned_never_nan(youngs, device, record_property):
    b = drop_scene(youngs, speed=2.0)
    dt = 10.0 * b.suggest_time_step().suggested
    with pytest.raises(InputError, match=r"exceeds the guidance.*use dt <= "):
        b.build(device, dt=dt, time_step_check="error")
    with pytest.warns(TimeStepWarning, match="Rayleigh time step"):
        sim = b.build(device, dt=dt)
    record_property("dt_s", dt)
    try:
        sim.step(int(0.02 / dt) + 1)
        record_property("outcome", "warned, ran to the end")
    except SimulationError as exc:  # stopped by the health check, state rolled back
        assert "detected at step" in str(exc)
        record_property(
            "outcome",
            "warned, stopped by the health check at step " + str(exc).split("detected at step ")[1].split(";")[0],
        )
    assert np.all(np.isfinite(sim.positions())) and np.all(np.isfinite(sim.velocities()))


def test_high_speed_impact_does_not_tunnel_through_a_wall_or_a_particle(device, record_property):
    """At 30 m/s the paper's soft material (E = 0.01 GPa) would overlap more than the radius by
    Hertz theory: the set-up says so. A wall still stops the particle (its normal never flips), and
    a stiff enough pair (E = 10 GPa) bounces off each other instead of passing through."""
    from sdfdem.stability import SoftContactWarning

    r = 0.004
    soft = Material(2000.0, 1e7, 0.2, restitution=0.8)
    b = SceneBuilder()
    b.add_particle(Shape.icosphere(r, cells_across=24), soft, position=(0.0, 0.0, 0.02), velocity=(0.0, 0.0, -30.0))
    b.add_plane((0, 0, -0.01), (0, 0, 1), soft)
    dt = b.suggest_time_step().suggested
    with pytest.warns(SoftContactWarning, match="would overlap up to"):
        sim = b.build(device, dt=dt, time_step_check="error")
    sim.step(int(2.5e-3 / dt))
    record_property("wall_dt_s", dt)
    record_property("wall_rebound_speed_m_s", float(sim.velocities()[0, 2]))
    assert sim.positions()[0, 2] > -0.01 and sim.velocities()[0, 2] > 10.0, "it bounced off the floor"
    stiff = Material(2000.0, 1e10, 0.2, restitution=0.8)
    b = SceneBuilder()
    b.add_particle(Shape.icosphere(r, cells_across=24), stiff, position=(0.03, 0.0, 0.0), velocity=(-30.0, 0.0, 0.0))
    b.add_particle(Shape.icosphere(r, cells_across=24), stiff, position=(-0.03, 0.0, 0.0), velocity=(30.0, 0.0, 0.0))
    dt = b.suggest_time_step().suggested
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither a soft-contact nor a tunnelling warning
        sim = b.build(device, dt=dt, time_step_check="error")
        sim.step(int(2.5e-3 / dt))
    x, v = sim.positions(), sim.velocities()
    record_property("pair_dt_s", dt)
    record_property("pair_rebound_speeds_m_s", [float(v[0, 0]), float(v[1, 0])])
    assert x[0, 0] > x[1, 0] and v[0, 0] > 20.0 > -20.0 > v[1, 0], "the two spheres bounced off each other"


@pytest.mark.parametrize("ratio_kind", ["mass", "size"])
def test_extreme_mass_or_size_ratio_conserves_momentum(ratio_kind, device, record_property):
    light = Material(2.0, 1e7, 0.2)
    heavy = Material(2000.0, 1e7, 0.2)
    b = SceneBuilder()
    if ratio_kind == "mass":  # equal spheres, 1:1000 in mass
        r1 = r2 = 0.005
        m1, m2 = light, heavy
    else:  # 1:10 in size, same material
        r1, r2 = 0.002, 0.02
        m1 = m2 = heavy
    b.add_particle(
        Shape.icosphere(r1, cells_across=24), m1, position=(-r1 - 0.0005, 0.0005, 0.0), velocity=(0.5, 0.0, 0.0)
    )
    b.add_particle(Shape.icosphere(r2, cells_across=32), m2, position=(r2, 0.0, 0.0))
    dt = b.suggest_time_step().suggested
    sim = b.build(device, dt=dt, time_step_check="error", features=Features(track_max_depth=True))
    mass = sim.masses()
    p0 = (mass[:, None] * sim.velocities()).sum(0)
    e0 = sim.energies()["kinetic"]
    sim.step(int(0.01 / dt))
    p1 = (mass[:, None] * sim.velocities()).sum(0)
    record_property("dt_s", dt)
    record_property("momentum_error", float(np.linalg.norm(p1 - p0) / np.linalg.norm(p0)))
    record_property("kinetic_after_over_before", sim.energies()["kinetic"] / e0)
    record_property("max_depth_over_small_radius", sim.max_depth() / r1)
    assert sim.max_depth() > 0.0, "they met"
    assert np.linalg.norm(p1 - p0) < 1e-5 * np.linalg.norm(p0)
    assert sim.energies()["kinetic"] <= e0 * 1.01
    assert sim.velocities()[0, 0] < 0.5, "the small one bounced"


@pytest.mark.parametrize("damping", ["pair", "node"])
def test_deep_initial_overlap_separates_within_an_energy_bound(damping, device, record_property):
    """Two spheres placed 40 % overlapping (the deepest initial overlap the builder accepts with a warning;
    50 % is refused, tests/test_careless.py): pushed apart, and the kinetic energy they leave with is at
    most the work the contact force can do (nothing is created); with the paper's per-point dashpots also at
    most the elastic energy the diagnostics report (under averaging that energy is not the potential of
    the averaged force, so the pair dashpot, which dissipates less, can leave with 7 % more)."""
    from sdfdem.overlaps import OverlapWarning

    mat = Material(2000.0, 1e7, 0.2, restitution=0.5)
    b = SceneBuilder()
    r = 0.005
    s = Shape.icosphere(r, cells_across=32)
    b.add_particle(s, mat, position=(-0.8 * r, 0.0, 0.0))
    b.add_particle(s, mat, position=(0.8 * r, 0.0, 0.0))
    dt = b.suggest_time_step().suggested
    with pytest.warns(OverlapWarning, match="start overlapping"):
        sim = b.build(device, dt=dt, features=Features(track_energy=True, normal_damping=damping),
                      time_step_check="error")
    stored = sim.energies()["elastic"]
    # the elastic force grows with the overlap, so the work it can do in separating the pair is at most the
    # initial force times the initial overlap
    work_bound = float(np.linalg.norm(sim.forces()[0])) * 0.4 * r
    assert stored > 0.0
    sim.step(int(0.02 / dt))
    x = sim.positions()
    record_property("dt_s", dt)
    record_property("kinetic_after_over_stored_elastic", sim.energies()["kinetic"] / stored)
    assert x[1, 0] - x[0, 0] > 2 * r, "separated"
    assert sim.energies()["kinetic"] <= work_bound, "no energy beyond what the contact force could do"
    if damping == "node":  # the per-point dashpots dissipate more than the averaged energy's error
        assert sim.energies()["kinetic"] <= 1.05 * stored, "no explosion of energy beyond what was stored"


def test_scene_far_from_the_origin_matches_the_scene_at_the_origin(device, record_property):
    """A scene offset by 1 km gives the same relative motion: centres are float64 and pair geometry
    is computed relative to one centre."""
    results = []
    for offset in (0.0, 1000.0):
        mat = Material(2000.0, 1e7, 0.2, restitution=0.5, friction=0.3)
        b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
        s = Shape.icosphere(0.005, cells_across=24)
        o = np.array([offset, -offset, offset])
        b.add_particle(s, mat, position=o + (0.0, 0.0, 0.0052), velocity=(0.05, 0.0, 0.0))
        b.add_particle(s, mat, position=o + (0.0101, 0.0, 0.0051), velocity=(-0.05, 0.0, 0.0))
        b.add_plane(o, (0, 0, 1), mat)
        sim = b.build(device, dt=2e-5)
        sim.step(5000)
        results.append((sim.positions() - o, sim.velocities()))
    record_property("dt_s", 2e-5)
    record_property("position_difference_m", float(np.abs(results[0][0] - results[1][0]).max()))
    record_property("velocity_difference_m_s", float(np.abs(results[0][1] - results[1][1]).max()))
    assert np.allclose(results[0][0], results[1][0], atol=1e-7)
    assert np.allclose(results[0][1], results[1][1], atol=1e-5)


def test_health_check_stops_a_run_that_goes_non_finite_and_rolls_back(device):
    b = drop_scene(1e7)
    sim = b.build(device, dt=1e-5, check_interval=50)
    sim.step(50)
    good = sim.positions()
    v = sim.state.velocity.numpy()
    v[0, 0] = np.nan
    sim.state.velocity.assign(v)
    with pytest.raises(SimulationError, match=r"non-finite state .* first particle 0.*rolled back to step 50"):
        sim.step(50)
    assert sim.step_count == 50 and np.array_equal(sim.positions(), good)


def test_particles_starting_outside_the_walls_are_refused(device):
    b = drop_scene(1e7)
    b.add_particle(Shape.icosphere(0.005, cells_across=16), Material(2000.0, 1e7, 0.2), position=(0, 0, -0.01))
    with pytest.raises(InputError, match=r"particle 1 .* behind wall 'plane0'"):
        b.build(device, dt=1e-5)


EXTREME = {  # shape, drop orientation (Euler degrees), expected resting height of the centre [m]
    "needle": (lambda: Shape.ellipsoid(0.01, 0.001, 0.001, name="needle"), {"x": 5.0, "y": 5.0}, 0.001),
    "flake": (lambda: Shape.ellipsoid(0.01, 0.01, 0.001, name="flake"), {"x": 20.0, "y": 10.0}, 0.001),
    "torus": (
        lambda: Shape.from_trimesh(
            __import__("trimesh").creation.torus(0.01, 0.003, major_sections=32, minor_sections=16), name="torus"
        ),
        {"x": 10.0, "y": 5.0},
        0.003,
    ),
    "cube_flat": (lambda: Shape.box(0.01, 0.01, 0.01, name="cube"), {}, 0.005),
    "cube_on_edge": (lambda: Shape.box(0.01, 0.01, 0.01, name="cube"), {"x": 44.0}, 0.005),
}


FLAKE_ROCKS = pytest.mark.xfail(
    reason="the averaging rule's limit cycle (see test_walls): a flake resting on many "
    "nodes keeps rocking, kinetic energy ~8e-9 J after 1.2 s instead of settling"
)


def _extreme_case(n, r, law):
    if (n, r) == ("flake", "average"):
        return pytest.param(n, r, law, marks=FLAKE_ROCKS)
    return (n, r, law)


@pytest.mark.parametrize(
    "name,reduction,friction_model",
    [_extreme_case(n, r, law) for n in sorted(EXTREME) for r in ("average", "sum")
     for law in ("regularised", "spring")],
)
def test_extreme_shapes_fall_stably_and_come_to_rest(name, reduction, friction_model, device, record_property):
    """Needles and flakes (aspect ratio 0.1), a torus (non-convex), a cube landing flat or tipping off
    an edge: no energy is gained, and each comes to rest lying on its broadest side."""
    from sdfdem.transforms import quat_from_euler_deg, rotate

    make, euler, rest_height = EXTREME[name]
    shape = make()
    q = quat_from_euler_deg(**euler)
    mat = Material(2000.0, 1e7, 0.2, restitution=0.3, friction=0.5)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_particle(shape, mat, position=(0.0, 0.0, -rotate(q, shape.vertices)[:, 2].min() + 0.001), orientation=q)
    b.add_plane((0, 0, 0), (0, 0, 1), mat)
    dt = b.suggest_time_step().suggested
    features = Features(track_energy=True, reduction=reduction, friction_model=friction_model)
    sim = b.build(device, dt=dt, features=features, time_step_check="error")
    e0 = sim.energies()["total"]
    mg = sim.masses()[0] * 9.81
    record_property("dt_s", dt)
    peak = e0
    for _ in range(20):  # 1.2 s
        sim.step(int(0.06 / dt))
        peak = max(peak, sim.energies()["total"])
        record_property("energy_peak_minus_start_j", peak - e0)
        record_property("kinetic_end_over_mgr", sim.energies()["kinetic"] / (mg * shape.bounding_radius))
        assert sim.energies()["total"] <= e0 + 1e-6 * abs(e0), "energy must not grow"
    record_property("floor_force_over_mg_minus_1", float(-sim.wall_reactions()[0, 2] / mg - 1.0))
    record_property("rest_height_m", float(sim.positions()[0, 2]))
    assert sim.energies()["kinetic"] < 1e-8 * mg * shape.bounding_radius, "at rest"
    assert -sim.wall_reactions()[0, 2] == pytest.approx(mg, rel=1e-3)
    assert sim.positions()[0, 2] == pytest.approx(rest_height, rel=0.03), "lying on its broadest side"


PILE_ROCKS = pytest.mark.xfail(
    strict=False,
    reason="the averaging rule's limit cycle (see test_walls): under the regularised law this pile's kinetic "
    "energy stays below 1e-7 m g R but can stop falling (1.5e-8 .. 6.4e-8 over the last 8 s); whether it falls "
    "into the cycle depends on round-off in the order of the force sums (runs agree to 4e-8 m at 0.05 s, to "
    "1e-4 m at 2 s), and the pair list's order tips it in",
)


@pytest.mark.parametrize("friction_model", [pytest.param("regularised", marks=PILE_ROCKS), "spring"])
def test_a_settled_pile_stays_at_rest_for_1e5_steps(friction_model, device, record_property):
    """A square pyramid of 14 spheres in a box, settled for 2 s, then held for 1e5 steps (8 s): the
    kinetic energy per particle stays below 1e-7 m g R, and no centre moves more than 5 % of a radius.
    Under the regularised law the kinetic energy keeps falling (soft Hertz contacts damp slow rocking
    weakly, so the last settling takes seconds; the law has no static friction, so a pile under
    shear would creep). Under the spring law the pile is held by its springs from the start: its
    kinetic energy sits at the float32 noise floor (~1e-13 m g R), where "falling" means nothing,
    and no centre moves more than 0.5 % of a radius."""
    mat = Material(2000.0, 1e7, 0.2, restitution=0.3, friction=0.5)
    r = 0.004
    d, h = 2.0 * r, math.sqrt(2.0) * r
    pts = [((i + 0.5) * d, (j + 0.5) * d, r) for i in range(3) for j in range(3)]
    pts += [((i + 1) * d, (j + 1) * d, r + h) for i in range(2) for j in range(2)] + [(1.5 * d, 1.5 * d, r + 2 * h)]
    pts = np.array(pts)
    pts[:, 2] += 1e-4 * np.arange(len(pts))  # no initial overlap
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_particles(Shape.icosphere(r, cells_across=24), mat, pts)
    for axis in range(3):
        n = np.zeros(3)
        n[axis] = 1.0
        b.add_plane(np.zeros(3), n, mat)
        if axis < 2:
            b.add_plane(n * 3 * d, -n, mat)
    dt = b.suggest_time_step().suggested
    sim = b.build(device, dt=dt, time_step_check="error", features=Features(friction_model=friction_model))
    sim.step(int(2.0 / dt))
    x0 = sim.positions()
    mgr = sim.masses()[0] * 9.81 * r
    ke = []
    for _ in range(10):
        sim.step(10000)  # 1e5 steps in all
        ke.append(sim.energies()["kinetic"] / len(pts) / mgr)
    record_property("dt_s", dt)
    record_property("kinetic_per_particle_over_mgr_max", max(ke))
    record_property("kinetic_per_particle_over_mgr_last", ke[-1])
    record_property("centre_drift_over_radius", float(np.max(np.linalg.norm(sim.positions() - x0, axis=1)) / r))
    drift = np.max(np.linalg.norm(sim.positions() - x0, axis=1))
    if friction_model == "regularised":
        assert max(ke) < 1e-7 and ke[-1] < ke[0], ke
        assert drift < 0.05 * r, "the pile does not creep"
    else:
        assert max(ke) < 1e-7, ke
        assert drift < 0.005 * r, "the pile is held"
    assert np.all(sim.positions()[:9, 2] < 1.01 * r) and sim.positions()[-1, 2] > r + 1.9 * h, "still a pyramid"
