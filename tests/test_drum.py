"""The rotating drum scene: its free-surface fit and its torque balance."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from sdfdem.scenes.drum.scene import regimes_for, surface_angle


@pytest.mark.parametrize("angle", [-35.0, 0.0, 28.0])
def test_the_surface_fit_recovers_the_angle_of_a_flat_bed(angle):
    """Centres filling a drum's cross-section below a line through the axis at a known angle."""
    inner, r = 0.05, 0.002
    rng = np.random.default_rng(1)
    pts = rng.uniform(-inner, inner, (20000, 2))
    below = pts[:, 1] < math.tan(math.radians(angle)) * pts[:, 0]
    inside = np.hypot(pts[:, 0], pts[:, 1]) < inner - r
    bed = pts[below & inside]
    assert surface_angle(bed[:, 0], bed[:, 1], inner, r) == pytest.approx(angle, abs=1.0)
    assert surface_angle(bed[:3, 0], bed[:3, 1], inner, r) is None  # too few slices to fit


def test_the_froude_number_names_mellmanns_regimes():
    assert regimes_for(1e-5) == ["slumping (Fr below 1e-4)"]
    assert regimes_for(5e-3) == ["slumping/rolling", "cascading"]
    assert regimes_for(0.3) == ["cataracting"] and regimes_for(2.0) == ["centrifuging"]


def test_a_small_drum_turns_its_bed_and_its_torque_balances_gravity(tmp_path):
    """124 spheres in a 4 cm drum at 60 rpm (Fr = 0.08): in steady rotation the drum's torque about its
    axis balances gravity's torque on the bed, M g x_cm, less the rate of the bed's angular momentum (about
    zero once steady), and the free surface stands at an angle."""
    out = subprocess.run([sys.executable, "-m", "sdfdem.app.cli", "run", "drum", "--device", "cpu", "--quiet",
                          "--diameter", "0.04", "--length", "0.016", "--radius", "0.002", "--rpm", "60",
                          "--settle", "0.15", "--revolutions", "0.75", "--dt", "4e-5", "--subdivisions", "1",
                          "--cells-across", "16", "--sample-every", "0.0004", "--contact-model", "node",  # (the
                          # scene's mechanics, under the paper's rule: the faster on the CPU)
                          "--json", "d.json"], cwd=tmp_path,
                         capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr
    m = json.loads((tmp_path / "d.json").read_text())
    assert m["particles_inside"] == m["particles"] == 124
    assert m["froude"] == pytest.approx((2.0 * math.pi) ** 2 * 0.02 / 9.81)
    assert "cascading" in m["regimes_mellmann_2001"]
    assert m["steady_samples"] >= 500
    # the bed's angular momentum: dL/dt = M g x_cm - T, with dL/dt from the window's ends (the rest is the
    # sampling error of the instantaneous torque's mean)
    assert abs(m["torque_balance_residual"]) < 0.02, m["torque_balance_residual"]
    assert m["power_mean"] < 0.0  # the particles resist the drum: the drive feeds the bed's dissipation
    assert 15.0 < abs(m["angle_deg_mean"]) < 70.0
