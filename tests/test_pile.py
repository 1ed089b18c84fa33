"""The lifted-box heap (``sdfdem run pile``): its angle measurement, and heaps that rolling friction steepens."""

import math

import numpy as np
import pytest

from sdfdem.app.runner import run_scene
from sdfdem.app.scene import option_defaults
from sdfdem.scenes import get_scene
from sdfdem.scenes.pile.scene import heap_angles

#: a small column (110 beads of 162 nodes) released on a 6 cm plate: 0.65 s simulated
# the scene's mechanics under the paper's rule: its heaps rest by 0.5 s; under the patch model (the default) the
# spheres roll without the node lattice's bumps and the small heap still moves then (45 % of it at mu_r = 0.1,
# 13 % at 1 s)
SMALL = {"column_width": 0.03, "fill_height": 0.06, "plate_width": 0.06, "cells_across": 16, "settle": 0.15,
         "collapse": 0.5, "contact_model": "node"}


def tent(angle_deg, plate=0.08, size=0.005, spacing=0.001):
    """Points filling a triangular heap on the plate (top at z = 0): a first grain layer one size thick,
    then a tent whose flanks rise at ``angle_deg`` from the plate's edges."""
    pts = []
    for x in np.arange(-0.5 * plate + 0.5 * spacing, 0.5 * plate, spacing):
        top = size + (0.5 * plate - abs(x)) * math.tan(math.radians(angle_deg))
        for z in np.arange(0.5 * spacing, top, spacing):
            pts.append((x, 0.0, z))
        pts.append((x, 0.0, top))
    return np.array(pts)


@pytest.mark.parametrize("angle", [20.0, 32.0])
def test_the_heap_measurement_recovers_the_angle_of_a_triangular_heap(angle):
    x = tent(angle)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(x), 1))
    heap = heap_angles(x, q, np.zeros((1, 3)), 0.0025, 0.08)
    assert heap["triangle_angle_deg"] == pytest.approx(angle, abs=0.5)
    assert heap["left_angle_deg"] == pytest.approx(angle, abs=0.5)
    assert heap["right_angle_deg"] == pytest.approx(angle, abs=0.5)


def test_rolling_friction_steepens_the_heap_and_every_particle_is_accounted_for():
    scene = get_scene("pile")
    rolling = {}
    for mu_r in (0.0, 0.1):
        m = run_scene(scene, option_defaults(scene, **SMALL, rolling_friction=mu_r), device="cpu", progress=False)
        assert m["in_scene_end"] + m["taken_out"] == m["particles_initial"]
        assert 0 < m["on_plate"] <= m["in_scene_end"] and m["taken_out"] > 0  # material ran off both edges
        rolling[mu_r] = m
    assert rolling[0.1]["at_rest"], rolling[0.1]["moving_fraction_end"]
    assert rolling[0.1]["triangle_angle_deg"] > rolling[0.0]["triangle_angle_deg"] + 5.0
    assert rolling[0.1]["on_plate"] > rolling[0.0]["on_plate"]
