"""Particles of one shape at their own sizes, and size distributions to draw them from."""

import numpy as np
import pytest

from sdfdem import Features, InputError, Material, SceneBuilder, Shape
from sdfdem.sizes import SizeDistribution

R = 0.004


def scene(device, scaled: bool, features=None):
    """A small sphere meeting a big one head-on, off-centre and spinning, beside the big one's twin resting
    on a floor under gravity: one shape at scales 1 and 2.5, or shapes built at the two sizes."""
    mat = Material(2000.0, 1e7, 0.3, restitution=0.5, friction=0.4)
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
    small = Shape.icosphere(R, subdivisions=2, cells_across=24)
    big = small if scaled else Shape.icosphere(2.5 * R, subdivisions=2, cells_across=24)
    s = 2.5 if scaled else 1.0
    b.add_particle(big, mat, (0.0, 0.0, 0.05), scale=s)  # the impact, high above the floor (a short fall)
    b.add_particle(small, mat, (-3.5 * R - 2e-4, 0.3 * R, 0.05), velocity=(0.5, 0.0, 0.0),
                   angular_velocity=(0.0, 0.0, 20.0))
    b.add_particle(big, mat, (0.1, 0.0, 2.5 * R + 1e-5), scale=s)  # resting on the floor
    b.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), mat)
    return b.build(device, dt=1e-5, features=features)


@pytest.mark.parametrize("features", [None, Features(contact_model="area", reduction="sum")], ids=["default", "area"])
def test_a_scaled_particle_moves_as_its_shape_built_at_that_size(features, device):
    """Scaling a shape by s scales its nodes by s and its exact SDF by s, so a particle at scale 2.5 is
    the sphere built 2.5 times larger: the same mass, inertia and motion, to float32 round-off (an
    oblique impact with friction and spin, and a particle settling on a floor)."""
    a, b = scene(device, True, features), scene(device, False, features)
    assert np.allclose(a.masses(), b.masses(), rtol=1e-6)
    assert np.allclose(a.model.particle_inertia.numpy(), b.model.particle_inertia.numpy(), rtol=1e-5)
    assert np.allclose(a.model.particle_radius.numpy(), b.model.particle_radius.numpy(), rtol=1e-6)
    a.step(4000)
    b.step(4000)  # 40 ms: the impact is over, the resting one has settled (the patch model's within 1e-4 of m g)
    va, vb = a.velocities(), b.velocities()
    assert np.linalg.norm(va[0] - va[1]) > 0.1 and va[0, 0] > 0.02, "they met and parted"
    assert np.allclose(va, vb, atol=1e-5 * 0.5), np.abs(va - vb).max()
    assert np.allclose(a.angular_velocities(), b.angular_velocities(), atol=1e-4 * 20.0)
    assert a.positions()[2, 2] == pytest.approx(b.positions()[2, 2], abs=1e-6 * R)
    mg = a.masses()[2] * 9.81
    assert -a.wall_reactions()[0, 2] == pytest.approx(mg, rel=2e-3) == -b.wall_reactions()[0, 2]


def test_scales_are_checked_by_name():
    mat = Material(2000.0, 1e7, 0.3)
    b = SceneBuilder()
    shape = Shape.icosphere(R, subdivisions=1, cells_across=16)
    with pytest.raises(InputError, match=r"scale 0.0 is outside"):
        b.add_particle(shape, mat, (0.0, 0.0, 0.0), scale=0.0)
    with pytest.raises(InputError, match="one scale per particle"):
        b.add_particles(shape, mat, [(0.0, 0.0, 0.0), (0.1, 0.0, 0.0)], scales=[1.0])


def test_a_sieve_curve_is_drawn_by_mass():
    """Sizes drawn from a sieve table (cumulative mass passing) pass the sieves by mass as the table says."""
    sieves = [0.002, 0.003, 0.004, 0.006]
    passing = [0.0, 0.25, 0.6, 1.0]
    dist = SizeDistribution.from_sieve(sieves, passing)
    d = dist.sample(200_000, seed=3)
    assert d.min() >= 0.002 and d.max() <= 0.006
    mass = d**3
    for size, fraction in zip(sieves, passing):
        assert mass[d <= size].sum() / mass.sum() == pytest.approx(fraction, abs=0.01)


@pytest.mark.parametrize("kind", ["normal", "lognormal", "uniform"])
def test_named_distributions_have_their_moments_by_number(kind):
    dist = {"normal": SizeDistribution.normal(0.004, 0.0005), "lognormal": SizeDistribution.lognormal(0.004, 0.2),
            "uniform": SizeDistribution.uniform(0.003, 0.005)}[kind]
    d = dist.sample(100_000, seed=1)
    if kind == "normal":
        assert d.mean() == pytest.approx(0.004, rel=2e-3) and d.std() == pytest.approx(0.0005, rel=2e-2)
    elif kind == "lognormal":
        assert np.median(d) == pytest.approx(0.004, rel=5e-3) and np.log(d).std() == pytest.approx(0.2, rel=2e-2)
    else:
        assert d.min() >= 0.003 and d.max() <= 0.005 and d.mean() == pytest.approx(0.004, rel=2e-3)
    assert np.all(d > 0.0)
    assert np.array_equal(d, dist.sample(100_000, seed=1)), "a seed repeats its draw"


def test_scales_for_a_shape_give_its_volume_equivalent_diameters():
    shape = Shape.ellipsoid(0.004, 0.003, 0.002, subdivisions=2, cells_across=16)
    dist = SizeDistribution.uniform(0.005, 0.006)
    scales = dist.scales_for(shape, 1000, seed=0)
    d_eq = (6.0 * shape.volume / np.pi) ** (1.0 / 3.0)
    assert np.allclose(scales * d_eq, dist.sample(1000, seed=0))


def test_bad_distributions_are_refused_by_name():
    with pytest.raises(InputError, match="increasing"):
        SizeDistribution.from_sieve([0.003, 0.002], [0.0, 1.0])
    with pytest.raises(InputError, match="from 0 to 1"):
        SizeDistribution.from_sieve([0.002, 0.003], [0.1, 0.9])
    with pytest.raises(InputError, match="std"):
        SizeDistribution.normal(0.004, -1.0)
    with pytest.raises(InputError, match="low < high"):
        SizeDistribution.uniform(0.005, 0.004)


def test_outputs_carry_each_particles_scale(tmp_path):
    from pxr import Usd, UsdGeom

    from sdfdem.io.usd import UsdRecorder

    mat = Material(2000.0, 1e7, 0.3)
    b = SceneBuilder()
    b.add_particles(Shape.icosphere(R, subdivisions=1, cells_across=16), mat, [(0.0, 0.0, 0.0), (0.05, 0.0, 0.0)],
                    scales=[1.0, 1.7])
    sim = b.build("cpu", dt=1e-5)
    rec = UsdRecorder(str(tmp_path / "run.usda"), sim, every_steps=10)
    rec.record()
    rec.close()
    stage = Usd.Stage.Open(str(tmp_path / "run.usda"))
    scales = np.array(UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Particles")).GetScalesAttr().Get())
    assert np.allclose(scales, [[1.0] * 3, [1.7] * 3])


def test_a_scaled_sphere_meets_the_hertz_impact_of_its_scaled_radius():
    """A 4 mm sphere at scale 2 (an 8 mm sphere) hitting a mesh floor head-on, elastic, under the area
    model at 2,562 nodes: peak force and contact time of Hertz for R = 8 mm (the mesh floor's own test
    measures 1.4 % / 3.3 % at this resolution unscaled)."""
    import math

    import trimesh

    from sdfdem.stability import hertz_contact_time

    mat = Material(2000.0, 1e7, 0.3, restitution=1.0, friction=0.0)
    b = SceneBuilder()
    r, s, speed = 0.004, 2.0, 0.5
    b.add_particle(Shape.icosphere(r, subdivisions=3, cells_across=48), mat, (0.0, 0.0, 1.01 * s * r),
                   velocity=(0.0, 0.0, -speed), scale=s)
    square = trimesh.Trimesh([[-0.05, -0.05, 0.0], [0.05, -0.05, 0.0], [0.05, 0.05, 0.0], [-0.05, 0.05, 0.0]],
                             [[0, 1, 2], [0, 2, 3]], process=False)
    b.add_mesh_wall(square, mat, thickness=0.002, position=(0.0, 0.0, -0.001))
    dt = 4e-6
    sim = b.build("cpu", dt=dt, features=Features(contact_model="area", reduction="sum"))
    peak, steps_in = 0.0, 0
    for _ in range(4000):
        sim.step(1)
        fz = -sim.wall_reactions()[0, 2]
        peak, steps_in = max(peak, fz), steps_in + (fz > 0.0)
        if steps_in and fz == 0.0 and sim.velocities()[0, 2] > 0.0:
            break
    m, radius = sim.masses()[0], s * r
    e_star = 1e7 / (2.0 * (1.0 - 0.09))
    overlap = (15.0 * m * speed**2 / (16.0 * e_star * math.sqrt(radius))) ** 0.4
    assert peak / ((4.0 / 3.0) * e_star * math.sqrt(radius) * overlap**1.5) == pytest.approx(1.0, abs=0.02)
    assert steps_in * dt / hertz_contact_time(m, radius, e_star, speed) == pytest.approx(1.0, abs=0.04)


def test_a_polydisperse_pack_has_the_requested_sizes():
    """Scales drawn from a lognormal and given to the builder: the built particles' volume-equivalent
    diameters follow it within sampling error (Kolmogorov-Smirnov distance below its 1 % critical value)."""
    from math import erf, log, sqrt

    shape = Shape.icosphere(R, subdivisions=1, cells_across=16)
    dist = SizeDistribution.lognormal(0.004, 0.25)
    n = 400
    b = SceneBuilder()
    grid = np.stack(np.meshgrid(*(np.arange(8) * 0.02,) * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    b.add_particles(shape, Material(2000.0, 1e7, 0.3), grid, scales=dist.scales_for(shape, n, seed=4))
    sim = b.build("cpu", dt=1e-5)
    d = np.sort((6.0 * shape.volume / np.pi) ** (1.0 / 3.0) * sim.model.scale_host)
    cdf = np.array([0.5 * (1.0 + erf(log(x / 0.004) / (0.25 * sqrt(2.0)))) for x in d])
    ks = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert ks < 1.63 / np.sqrt(n), ks
    assert np.allclose(sim.masses(), 2000.0 * shape.volume * sim.model.scale_host**3, rtol=1e-6)
