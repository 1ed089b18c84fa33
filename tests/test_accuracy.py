"""Convergence of the contact models on the two-sphere Hertz impact (e = 1, no gravity)."""

import pytest

from sdfdem.app.runner import run_scene
from sdfdem.app.scene import option_defaults
from sdfdem.scenes import get_scene


def impact(level, **model):
    scene = get_scene("collision")
    opts = option_defaults(scene, shape="sphere", orientation="random", seed=0, subdivisions=level,
                           sample_every=1, **model)
    m = run_scene(scene, opts, device="cpu", progress=False)
    return max(abs(m["max_force_over_hertz"] - 1.0), abs(m["contact_time_over_hertz"] - 1.0)), m


def test_area_model_converges_to_hertz_as_nodes_are_refined():
    errors = {}
    for level in (3, 4, 5):  # 642, 2562, 10242 nodes
        errors[level], m = impact(level, reduction="sum", contact_model="area")
        assert abs(m["kinetic_ratio"] - 1.0) < 1e-3
    assert errors[3] > errors[4] > errors[5], errors
    assert errors[5] < 0.05, f"within 5 % of Hertz at 10242 nodes: {errors}"


def test_paper_averaging_does_not_converge():
    """The paper's rule gives a force that depends on the mean depth of however many nodes touch: it
    softens as the surface is refined instead of approaching Hertz (documented, not a target)."""
    e3, m3 = impact(3)
    e5, m5 = impact(5)
    assert e5 > 0.2 and m5["max_force_over_hertz"] < m3["max_force_over_hertz"] < 1.0


def test_area_model_needs_summing():
    from sdfdem import Features, InputError

    with pytest.raises(InputError, match="pass reduction='sum'"):
        Features(contact_model="area", reduction="average")
