"""Torque-free rigid-body rotation: the integrator conserves kinetic energy and angular momentum."""

import numpy as np
import pytest

from sdfdem import Features, Material, SceneBuilder, Shape


@pytest.mark.parametrize("axis", ["major", "middle"])
def test_torque_free_asymmetric_body_conserves_energy_and_momentum(axis, device):
    shape = Shape.box(0.03, 0.02, 0.01, cells_across=32)  # principal moments all different
    inertia = shape.principal_inertia
    order = np.argsort(inertia)  # smallest, middle, largest moment
    spin = order[1] if axis == "middle" else order[2]
    omega_body = np.full(3, 0.02)
    omega_body[spin] = 1.0  # mostly about one axis; about the middle axis this tumbles
    dt = 0.01 / np.linalg.norm(omega_body)  # |omega| dt = 0.01
    b = SceneBuilder()
    b.add_particle(shape, Material(2000.0, 1e7, 0.2), position=(0, 0, 0), angular_velocity=omega_body)
    # no contacts here, so the contact time-step guidance does not apply
    sim = b.build(device, dt=dt, features=Features(rotation=True), time_step_check="off")
    e0 = sim.energies()["rotational"]
    l0 = sim.angular_momenta()[0]
    energy_err, momentum_err, min_alignment = 0.0, 0.0, 1.0
    body_x = []
    for _ in range(100):
        sim.step(100)  # 1e4 steps in all
        energy_err = max(energy_err, abs(sim.energies()["rotational"] / e0 - 1.0))
        momentum_err = max(momentum_err, np.linalg.norm(sim.angular_momenta()[0] - l0) / np.linalg.norm(l0))
        body_x.append(np.linalg.norm(sim.orientations()[0]))
        omega = sim.angular_velocities()[0]
        min_alignment = min(min_alignment, np.dot(omega, l0) / (np.linalg.norm(omega) * np.linalg.norm(l0)))
    assert energy_err < 1e-4
    assert momentum_err < 1e-4
    assert np.allclose(body_x, 1.0, atol=1e-6), "orientation must stay a unit quaternion"
    if axis == "middle":  # the unstable axis: omega must swing away from L (the body tumbles)
        assert min_alignment < 0.95
    else:  # the stable major axis: omega stays close to L
        assert min_alignment > 0.999
    assert np.all(np.abs(sim.positions()) == 0.0)
