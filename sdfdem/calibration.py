"""Calibrating scene options against measured metrics: GrainLearning drives the sweep runner.

GrainLearning (Cheng et al., https://grainlearning.readthedocs.io) is a Bayesian calibration toolbox
made for DEM: its iterative Bayesian filter weighs an ensemble of parameter samples by how well each
run reproduces the observations, then draws the next ensemble from a Gaussian mixture trained on
those weights, so each iteration samples closer to the parameters that fit. Each ensemble here is
one sweep (``sdfdem.sweep.run_sweep``, Ray tasks), so the runs of an iteration go in parallel on
whatever Ray has (local CPUs, a GPU, a cluster) and an interrupted calibration resumes: the first
ensemble is a Halton sequence and the later ones come from a seeded mixture, so rerunning the same
calibration draws the same samples, and the sweep skips the runs already in its table.

    from sdfdem.calibration import calibrate
    result = calibrate("pile", {"friction": (0.1, 0.8), "rolling_friction": (0.0, 0.15)},
                       {"triangle_angle_deg": 25.0}, out="calib/pile", samples=10, iterations=3)
    result.mean, result.std    # posterior mean and standard deviation of each parameter

Needs ``pip install "sdfdem[calibrate]"`` (GrainLearning, GPL-2.0, and Ray).

What the uncertainty means: GrainLearning sets the likelihood's width (sigma, relative to the
observation) so that the ensemble keeps an effective sample size of ``ess_target`` of its samples;
the posterior's spread is then what the ensemble cannot tell apart at that width. A parameter that
the observations do not constrain (two parameters against one angle: any point on a curve fits)
keeps a wide spread, and ``result.samples`` shows the curve.

A metric that scatters between runs of the same parameters (a heap's angle depends on how its particles
were placed: ``seed``) makes one run a noisy reading of its sample. ``seeds=K`` runs every sample K times
(scene option ``seed`` = 0 .. K-1) and hands GrainLearning the mean; ``noise`` (metric -> its standard
deviation between seeds of one sample, in the metric's units) keeps the likelihood at least as wide as
the noise of that mean (std / sqrt(K)), so the posterior cannot collapse on one lucky sample: without it
GrainLearning narrows the width until only ``ess_target`` of the ensemble carries weight, however noisy
the metric.

A run that fails its health check (a sample whose parameters make the scene blow up) has no metrics:
it is given a misfit of :data:`FAILED_MISFIT` times the observations, which leaves it no posterior
weight, and its entry in ``result.samples`` holds the ``error``. An iteration whose runs all fail
stops the calibration with that error.
"""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError, SimulationError

#: Relative misfit given to a run that failed its health check (its posterior weight is then nil).
FAILED_MISFIT = 1000.0


@dataclass
class CalibrationResult:
    """What a calibration found.

    ``mean`` / ``std``: the posterior mean and standard deviation of each parameter over the last
    ensemble; ``most_probable``: the sample of the last ensemble with the highest posterior weight,
    and ``most_probable_metrics`` what its run measured; ``samples``: every run of every iteration
    (parameters, metrics, posterior weight within its iteration); ``runs``: how many scene runs it took,
    samples times seeds (those of an earlier, interrupted attempt included); ``wall_s``: this call's wall time.
    """

    parameters: list[str]
    targets: dict[str, float]
    mean: dict[str, float]
    std: dict[str, float]
    most_probable: dict[str, float]
    most_probable_metrics: dict[str, float]
    iterations: int
    runs: int
    wall_s: float
    sigma: list[float] = field(default_factory=list)
    samples: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def calibrate(scene: str, parameters: dict, targets: dict, *, out: str, fixed: dict | None = None,
              samples: int = 10, iterations: int = 3, device: str = "cpu", steps: int | None = None,
              time: float | None = None, weights: dict | None = None, ess_target: float = 0.3,
              seed: int = 0, address: str | None = None, num_cpus: int | None = None,
              worlds_per_task: int | str = 1, seeds: int = 1, noise: dict | None = None,
              progress: bool = True) -> CalibrationResult:
    """Calibrate ``parameters`` (scene option -> (low, high)) so that the scene's metrics match
    ``targets`` (metric name -> measured value).

    Args:
        scene: a scene name (``sdfdem list``).
        parameters: the options to calibrate and their prior ranges (uniform).
        targets: the measured values of the scene's scalar metrics (as ``sdfdem run`` reports them).
        out: the folder for the sweeps (``iter0/``, ``iter1/``, ... each with its ``results.csv``)
            and ``calibration.json``.
        fixed: options every run shares.
        samples: runs per iteration; iterations: at most this many ensembles (GrainLearning stops
            earlier once its sigma falls below its tolerance).
        device, steps, time: each run's device and length (as in a sweep file).
        weights: metric name -> relative weight of its misfit (default: all equal).
        ess_target: the effective sample size GrainLearning keeps, as a fraction of ``samples``.
        seed: seed of the mixture the later ensembles are drawn from.
        address, num_cpus: the Ray cluster to attach to, or the local instance's CPUs.
        worlds_per_task: runs per Ray task, stepped as the worlds of one simulator (a sweep's
            ``worlds_per_task``; ``"auto"`` sizes them to the device: tens of worlds on a GPU).
        seeds: runs per sample, with the scene's ``seed`` option 0 .. seeds-1; the sample's metrics are their
            mean (over the runs that did not fail), each run's are kept in ``samples[i]["metrics_by_seed"]`` (None for a
            failed run, in the order of ``samples[i]["run_ids"]``).
        noise: metric -> standard deviation of the metric between seeds [its units]: the likelihood's width
            is kept at least that of the seeds' mean (GrainLearning's ``sigma_lower_bound``).
    """
    try:
        from grainlearning import BayesianCalibration
    except ImportError:
        raise InputError("calibration runs on GrainLearning: pip install \"sdfdem[calibrate]\" "
                         "(or pip install grainlearning ray)") from None
    from .sweep import check_sweep, expand_runs, run_sweep

    names = list(parameters)
    metric_names = list(targets)
    if not names or not metric_names:
        raise InputError("a calibration needs at least one parameter (option -> (low, high)) and one target "
                         "(metric -> measured value)")
    for name, bounds in parameters.items():
        if len(bounds) != 2 or not float(bounds[0]) < float(bounds[1]):
            raise InputError(f"parameter {name!r} has range {bounds!r}; give (low, high) with low < high")
    for name, value in targets.items():
        if not np.isfinite(float(value)) or float(value) == 0.0:
            raise InputError(f"target {name!r} = {value!r}: GrainLearning weighs misfits relative to the observed "
                             "value, so it must be finite and non-zero")
    seeds = int(seeds)
    if seeds < 1:
        raise InputError(f"seeds = {seeds}: give at least 1 run per sample")
    if seeds > 1 and ("seed" in (fixed or {}) or "seed" in names):
        raise InputError("seeds > 1 sets the scene's seed option (0 .. seeds-1) itself; drop 'seed' from fixed "
                         "and parameters, or pass seeds=1")
    noise = {str(k): float(v) for k, v in (noise or {}).items()}
    for name, value in noise.items():
        if name not in targets:
            raise InputError(f"noise is given for {name!r}, which is no target; targets are {sorted(targets)}")
        if not (np.isfinite(value) and value > 0.0):
            raise InputError(f"noise[{name!r}] = {value!r}: give the metric's standard deviation between seeds, "
                             "finite and > 0")
    if samples < 2 or iterations < 1:
        raise InputError(f"samples = {samples}, iterations = {iterations}: a calibration needs at least 2 samples "
                         "and 1 iteration")
    fixed = dict(fixed or {})
    overlap = set(fixed) & set(names)
    if overlap:
        raise InputError(f"options {sorted(overlap)} are both fixed and calibrated; drop them from fixed")
    lows = [float(parameters[n][0]) for n in names]
    highs = [float(parameters[n][1]) for n in names]
    check_sweep({"scene": scene, "fixed": fixed, "runs": [dict(zip(names, lows)), dict(zip(names, highs))],
                 "worlds_per_task": worlds_per_task}, "the calibration")  # refused before any run
    os.makedirs(out, exist_ok=True)
    history: list[dict] = []
    t0 = _now()

    def sweep_spec(iteration: int, rows: np.ndarray) -> dict:
        spec = {"scene": scene, "device": device, "out": os.path.join(out, f"iter{iteration}"), "fixed": fixed,
                "runs": [{n: float(v) for n, v in zip(names, row)} for row in rows],
                "worlds_per_task": worlds_per_task}
        if seeds > 1:
            spec["seeds"] = list(range(seeds))  # the sweep runs each sample once per seed, in order
        if steps is not None:
            spec["steps"] = int(steps)
        if time is not None:
            spec["time"] = float(time)
        return spec

    def run_ensemble(calibration) -> None:  # GrainLearning's callback: run the ensemble, hand back its metrics
        system = calibration.system
        spec = sweep_spec(calibration.curr_iter, system.param_data)
        run_sweep(spec, address=address, num_cpus=num_cpus, progress=progress)
        found = _rows_by_id(os.path.join(spec["out"], "results.csv"))
        data = np.zeros((system.num_samples, len(metric_names), 1))
        entries = []
        runs = expand_runs(spec)
        for i in range(system.num_samples):
            group = runs[i * seeds:(i + 1) * seeds]  # the sample's runs, one per seed
            by_seed, errors = [], []
            for run in group:
                row = found.get(run["_id"])
                if row is None:
                    raise RuntimeError(f"run {run['_id']} of iteration {calibration.curr_iter} left no row in "
                                       f"{spec['out']}/results.csv")
                if row.get("status") == "failed":
                    errors.append(row.get("error"))
                    by_seed.append(None)  # aligned with run_ids
                    continue
                metrics = {}
                for metric in metric_names:
                    value = row.get(metric, "")
                    if value in ("", "None"):
                        raise InputError(f"run {run['_id']} ({_describe(run, names)}) did not report metric "
                                         f"{metric!r}; its metrics are "
                                         f"{sorted(k for k in row if not k.startswith('option.'))}")
                    metrics[metric] = float(value)
                by_seed.append(metrics)
            entry = {"iteration": calibration.curr_iter, "run_id": group[0]["_id"],
                     "parameters": {n: group[0][n] for n in names}}
            if seeds > 1:
                entry["run_ids"] = [r["_id"] for r in group]
                entry["metrics_by_seed"] = by_seed
            ok = [r for r in by_seed if r is not None]
            if not ok:  # no metrics: a misfit of FAILED_MISFIT, so its weight is nil
                data[i, :, 0] = [float(targets[m]) * (1.0 + FAILED_MISFIT) for m in metric_names]
                entries.append({**entry, "metrics": {}, "error": errors[0]})
                continue
            mean = {m: float(np.mean([r[m] for r in ok])) for m in metric_names}
            data[i, :, 0] = [mean[m] for m in metric_names]
            if errors:
                entry["failed_seeds"] = len(errors)
            entries.append({**entry, "metrics": mean})
        failed = [e for e in entries if "error" in e]
        if len(failed) == len(entries):
            raise SimulationError(f"every run of calibration iteration {calibration.curr_iter} failed its health "
                                  f"check, e.g. run {failed[0]['run_id']} "
                                  f"({_describe(failed[0]['parameters'], names)}): {failed[0]['error']}; narrow the "
                                  "parameter ranges or shorten dt")
        system.set_sim_data(data)
        history.extend(entries)

    class Calibration(BayesianCalibration):
        def compute_errors(self):
            """Each run's mean misfit relative to the observations (GrainLearning's own divides by the
            observations' range, which is zero for a single measured value)."""
            obs = self.system.obs_data[:, 0]
            self.error_array = np.mean(np.abs(self.system.sim_data[:, :, 0] - obs) / np.abs(obs), axis=1)
            self.gl_errors.append(float(np.dot(self.error_array, self.inference.posterior)))

    weight = [1.0 / float((weights or {}).get(m, 1.0)) for m in metric_names]
    system = {"param_names": names, "param_min": lows, "param_max": highs, "num_samples": int(samples),
              "obs_data": [[float(targets[m])] for m in metric_names], "obs_names": metric_names,
              "ctrl_data": [0.0], "inv_obs_weight": weight}
    if noise:
        system["sigma_lower_bound"] = likelihood_floor(targets, noise, weight, seeds)
    calibration = Calibration.from_dict({
        "num_iter": int(iterations),
        "callback": run_ensemble,
        "system": system,
        "inference": {"Bayes_filter": {"ess_target": float(ess_target), "scale_cov_with_max": True},
                      "sampling": {"max_num_components": 2, "random_state": int(seed), "slice_sampling": False}},
        "save_fig": -1,
    })
    import ray

    started = not ray.is_initialized()
    if started:  # one Ray instance for every iteration's sweep
        ray.init(address=address, num_cpus=num_cpus, include_dashboard=False, log_to_driver=False,
                 ignore_reinit_error=True)
    try:
        calibration.run()
    finally:
        if started:
            ray.shutdown()
    done = len({e["iteration"] for e in history})
    posterior = np.asarray(calibration.inference.posterior)
    last = [e for e in history if e["iteration"] == max(e["iteration"] for e in history)]
    for entry, w in zip(last, posterior):
        entry["weight"] = float(w)
    mean = calibration.system.estimated_params[-1]
    std = calibration.system.estimated_params_cv[-1] * np.abs(mean)
    best = int(np.argmax(posterior))
    result = CalibrationResult(
        parameters=names, targets={m: float(targets[m]) for m in metric_names},
        mean={n: float(v) for n, v in zip(names, mean)}, std={n: float(v) for n, v in zip(names, std)},
        most_probable=dict(last[best]["parameters"]), most_probable_metrics=dict(last[best]["metrics"]),
        iterations=done, runs=sum(len(e.get("run_ids", [e["run_id"]])) for e in history), wall_s=_now() - t0,
        sigma=[float(np.ravel(s)[0]) for s in calibration.inference.sigma_list], samples=history)
    with open(os.path.join(out, "calibration.json"), "w") as f:
        json.dump({"scene": scene, "fixed": fixed, "device": device, "ranges": {n: [lo, hi] for n, lo, hi in
                                                                               zip(names, lows, highs)},
                   **result.as_dict()}, f, indent=1)
    return result


def likelihood_floor(targets: dict, noise: dict, inv_weights: list, seeds: int) -> float:
    """GrainLearning's sigma below which the likelihood would be narrower than the noise of a ``seeds``-run mean.

    Its covariance of metric m is ``sigma * w_m * obs_m^2`` (``scale_cov_with_max``: obs_m the observation; w_m
    the inverse weight normalised to a unit determinant), so sigma >= noise_m^2 / (seeds w_m obs_m^2) keeps
    every metric's width at least its noise (std / sqrt(seeds)); metrics without a noise do not bound it."""
    w = np.asarray(inv_weights, dtype=float)
    w = w * np.prod(w) ** (-1.0 / len(w))  # GrainLearning's normalisation (compute_inv_normalized_sigma)
    floor = 0.0
    for m, wm in zip(targets, w):
        if m in noise:
            floor = max(floor, noise[m] ** 2 / (seeds * wm * float(targets[m]) ** 2))
    return floor


def _rows_by_id(table: str) -> dict:
    if not os.path.isfile(table):
        return {}
    with open(table, newline="") as f:
        return {row["run_id"]: row for row in csv.DictReader(f)}


def _describe(run: dict, names: list[str]) -> str:
    return ", ".join(f"{n} = {run[n]:.4g}" for n in names)


def _now() -> float:
    return time.perf_counter()
