"""Calibration by GrainLearning driving the sweep runner."""

import csv
import math

import numpy as np
import pytest

from sdfdem import InputError

pytest.importorskip("ray")
pytest.importorskip("grainlearning")

from sdfdem.calibration import calibrate, likelihood_floor  # noqa: E402

#: tiny head-on impacts of two icosahedra (a few thousand steps each)
IMPACT = {"shape": "icosahedron", "cells_across": 16, "gap": 1e-4}


def table_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_calibration_finds_the_restitution_that_gives_a_measured_rebound_and_resumes(tmp_path):
    """The rebound ratio a run measures rises monotonically with the input restitution, so the input that
    reproduces a measured rebound of 0.5 is known from the runs themselves: the posterior mean must be
    within two standard deviations (and 0.05) of it, its spread at most half the prior's, and a rerun
    must redo nothing."""
    out = str(tmp_path / "cal")
    kw = dict(out=out, fixed=IMPACT, samples=6, iterations=2, num_cpus=2, progress=False)
    result = calibrate("collision", {"restitution": (0.2, 0.9)}, {"restitution": 0.5}, **kw)
    assert result.runs == 12 and result.iterations == 2
    e_in = np.array([s["parameters"]["restitution"] for s in result.samples])
    e_out = np.array([s["metrics"]["restitution"] for s in result.samples])
    order = np.argsort(e_out)
    assert np.all(np.diff(e_in[order]) > 0.0), "the rebound should rise with the input restitution"
    wanted = float(np.interp(0.5, e_out[order], e_in[order]))
    mean, std = result.mean["restitution"], result.std["restitution"]
    assert abs(mean - wanted) < min(2.0 * std, 0.05), (mean, std, wanted)
    assert std < 0.5 * (0.9 - 0.2) / math.sqrt(12.0)  # at most half the uniform prior's spread
    assert abs(result.most_probable_metrics["restitution"] - 0.5) < 0.03
    again = calibrate("collision", {"restitution": (0.2, 0.9)}, {"restitution": 0.5}, **kw)
    for k in range(2):  # the same samples drawn again: every run found in its iteration's table
        assert len(table_rows(f"{out}/iter{k}/results.csv")) == 6
    assert again.mean == result.mean


def test_bad_calibrations_are_refused_by_name(tmp_path):
    out = str(tmp_path / "c")
    with pytest.raises(InputError, match="low < high"):
        calibrate("collision", {"restitution": (0.9, 0.2)}, {"restitution": 0.5}, out=out)
    with pytest.raises(InputError, match="non-zero"):
        calibrate("collision", {"restitution": (0.2, 0.9)}, {"restitution": 0.0}, out=out)
    with pytest.raises(InputError, match="both fixed and calibrated"):
        calibrate("collision", {"restitution": (0.2, 0.9)}, {"restitution": 0.5}, out=out,
                  fixed={"restitution": 0.5})
    with pytest.raises(InputError, match="no option 'restitutio'"):
        calibrate("collision", {"restitutio": (0.2, 0.9)}, {"restitution": 0.5}, out=out)
    with pytest.raises(InputError, match="at least 2 samples"):
        calibrate("collision", {"restitution": (0.2, 0.9)}, {"restitution": 0.5}, out=out, samples=1)


def test_seeds_average_each_sample_and_noise_keeps_the_likelihood_wide(tmp_path):
    """seeds=2: every sample runs at seed 0 and 1 (random orientations of the icosahedra, which change the
    rebound) and GrainLearning is handed their mean; noise bounds its width from below, so no iteration's
    sigma falls under the floor that keeps the likelihood as wide as the mean's noise (0.02 here; without
    noise the same calibration narrows its second iteration's sigma to 0.0059)."""
    out = str(tmp_path / "cal")
    noise = {"restitution": 0.1}
    result = calibrate("collision", {"restitution": (0.2, 0.9)}, {"restitution": 0.5}, out=out,
                       fixed={**IMPACT, "orientation": "random"}, samples=4, iterations=2, seeds=2, noise=noise,
                       num_cpus=2, progress=False)
    assert result.runs == 16 and len(result.samples) == 8
    rows = {}
    for k in range(2):
        for row in table_rows(f"{out}/iter{k}/results.csv"):
            rows[row["run_id"]] = row
    spread = []
    for sample in result.samples:
        by_seed = [r["restitution"] for r in sample["metrics_by_seed"]]
        assert len(by_seed) == 2 and len(sample["run_ids"]) == 2
        assert sample["metrics"]["restitution"] == pytest.approx(np.mean(by_seed), rel=1e-12)
        seeds = sorted(int(float(rows[i]["option.seed"])) for i in sample["run_ids"])
        assert seeds == [0, 1]
        spread.append(abs(by_seed[0] - by_seed[1]))
    assert max(spread) > 1e-3, "the seeds should give different rebounds (random orientations)"
    floor = likelihood_floor({"restitution": 0.5}, noise, [1.0], 2)
    assert floor == pytest.approx(0.1 ** 2 / (2 * 0.5 ** 2))
    assert min(result.sigma) >= floor * (1.0 - 1e-6), (result.sigma, floor)


def test_bad_seeds_and_noise_are_refused_by_name(tmp_path):
    out = str(tmp_path / "c")
    args = ("collision", {"restitution": (0.2, 0.9)}, {"restitution": 0.5})
    with pytest.raises(InputError, match="seeds = 0"):
        calibrate(*args, out=out, seeds=0)
    with pytest.raises(InputError, match="drop 'seed'"):
        calibrate(*args, out=out, seeds=2, fixed={"seed": 3})
    with pytest.raises(InputError, match="which is no target"):
        calibrate(*args, out=out, noise={"kinetic_ratio": 0.1})
    with pytest.raises(InputError, match=r"noise\['restitution'\]"):
        calibrate(*args, out=out, noise={"restitution": -1.0})
