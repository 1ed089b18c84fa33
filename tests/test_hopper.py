"""The hopper scene: a reduced run that must hold the physics, and the pile analysis."""

import numpy as np
import pytest

from sdfdem.analysis import hopper_piles, resting_mask, world_vertices
from sdfdem.runner import run_scene
from sdfdem.scene import option_defaults
from sdfdem.scenes import get_scene
from sdfdem.shapes import Shape


def synthetic_pile(angle_deg, r, x0, x1, base):
    """Spheres (radius r) forming a symmetric triangular pile on [x0, x1] standing on ``base``: a
    surface layer tangent to the two flank lines of slope ``angle_deg``, a bottom row, and a fill
    between them; no sphere crosses the flanks or the base."""
    th = np.radians(angle_deg)
    mid = 0.5 * (x0 + x1)

    def line(x):
        return base + np.tan(th) * np.minimum(x - x0, x1 - x)

    centres = []
    for sign, start in ((+1, x0), (-1, x1)):  # surface layers, tangent to each flank from below
        along = np.array([sign * np.cos(th), np.sin(th)])
        normal = np.array([-sign * np.sin(th), np.cos(th)])
        for s in np.arange(0.0, (mid - x0) / np.cos(th), 2.0 * r):
            c = np.array([start, base]) + s * along - r * normal
            if c[1] >= base + r and abs(c[0] - mid) > r:
                centres.append(c)
    for x in np.arange(x0 + r, x1 - r, 2.0 * r):  # bottom row and fill, kept below the surface layer
        for z in np.arange(base + r, line(x) - r / np.cos(th) - 2.0 * r + 1e-12, 2.0 * r):
            centres.append(np.array([x, z]))
    c = np.array(centres)
    return np.c_[c[:, 0], np.full(len(c), 0.01), c[:, 1]]


@pytest.mark.parametrize("angle", [15.0, 25.4, 33.0])
def test_analysis_recovers_the_angle_of_a_synthetic_pile(angle):
    sphere = Shape.icosphere(0.0035, cells_across=8)
    r = sphere.bounding_radius
    plate, plate_top = (0.035, 0.145), 0.15
    upper = synthetic_pile(angle, r, *plate, plate_top)
    lower = synthetic_pile(angle, r, 0.01, 0.17, 0.0)  # a floor pile in the left half, crest away from the wall
    ident = np.tile([0.0, 0.0, 0.0, 1.0], (max(len(upper), len(lower)), 1))
    assert resting_mask(np.vstack([upper, lower]), r, [0.0, plate_top]).all()

    def verts(pos):
        return world_vertices(pos, ident[: len(pos)], [sphere.vertices], np.zeros(len(pos), dtype=int))

    piles = hopper_piles(verts(upper), verts(lower), plate_x=plate, plate_top=plate_top, box_x=(0.0, 0.36),
                         particle_size=2 * r)
    assert piles["upper"]["left_angle"] == pytest.approx(angle, abs=0.5)
    assert piles["upper"]["right_angle"] == pytest.approx(angle, abs=0.5)
    left = piles["lower"]["left"]
    assert left["inner_angle"] == pytest.approx(angle, abs=0.5)
    assert left["outer_angle"] == pytest.approx(angle, abs=0.5)
    assert piles["mean_angle"] == pytest.approx(angle, abs=0.5)


def test_reduced_hopper_on_the_cpu_holds_the_physics():
    scene = get_scene("hopper")
    options = option_defaults(scene, scale=0.15, particles=120, duration=1.6, min_settle_time=0.4,
                              max_settle_time=0.8, sample_every=0.02)
    m = run_scene(scene, options, device="cpu", progress=False)
    s = {k: np.asarray(v) for k, v in m["series"].items()}
    n = m["particle_count"]
    assert n == 120 and m["time"] == pytest.approx(1.6)
    assert s["outside_box"].max() == 0 and m["all_inside_box"], "particles stay inside the box"
    opened = m["door_open_time"]
    assert opened is not None and 0.4 <= opened <= 0.8
    before = s["t"] < opened - 1e-9
    assert np.all(s["retained"][before] == n), "the closed doors hold every particle above the plate"
    assert s["mean_speed"][before][-1] < 0.02, "the particles have settled when the doors open"
    assert m["retained"] < 0.6 * n, "most particles drain through the openings"
    assert m["retained"] > 0.1 * n, "a stagnant pile stays on the plate"
    assert np.all(np.diff(s["retained"][~before]) <= 0), "nothing climbs back onto the plate"
    piles = m["piles"]["upper"]
    assert piles["crest_z"] > options.plate_height + 2 * m["shape"]["bounding_radius"], "the pile stands up"
    assert m["upper_left_angle"] is not None and m["upper_right_angle"] is not None
    assert 5.0 < m["upper_mean_angle"] < 45.0
    assert s["kinetic"][-1] < 0.05 * s["kinetic"].max(), "the system calms down after draining"
