"""Scenes and the runner that the CLI and Python scripts share.

A scene (a module in ``scenes/``, registered in ``sdfdem.scenes.SCENES``) subclasses :class:`Scene`:
it declares its options, builds a :class:`~sdfdem.Simulator`, samples its own metrics while the
run goes, and returns them at the end. :func:`run_scene` drives it: steps in chunks between
samples, shows a progress bar on a terminal, times the run, writes the JSON and the pictures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings

import numpy as np
import warp as wp

from .devices import resolve_device
from .errors import InputError


class Scene:
    """Base class of runnable scenes."""

    name: str = ""
    help: str = ""

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Add the scene's own options to the ``sdfdem run SCENE`` parser."""

    def build(self, options: argparse.Namespace, device):
        """Return the Simulator of this scene on ``device``."""
        raise NotImplementedError(f"scene {self.name!r} must implement build()")

    def default_steps(self, options: argparse.Namespace, sim) -> int:
        """Steps run when neither --steps nor --time is given."""
        raise NotImplementedError(f"scene {self.name!r} must implement default_steps()")

    def sample_interval(self, options: argparse.Namespace, sim) -> int:
        """Steps between calls of :meth:`sample` (host reads happen only then)."""
        return 100

    def sample(self, sim) -> None:
        """Record the scene's time series at the current step (host side)."""

    def finished(self, sim) -> bool:
        """True when the scene's own stop condition holds (checked after each sample; used only
        when the run length was not given explicitly)."""
        return False

    def before_chunk(self, sim) -> None:
        """Called before each chunk of steps (e.g. to open gates at their time)."""

    def finish(self, sim) -> dict:
        """The scene's own metrics at the end of the run (JSON-serialisable)."""
        return {}

    def plot(self, metrics: dict, path: str) -> None:
        """Write the scene's PNG(s) from ``metrics`` to ``path``."""


def option_defaults(scene: Scene, **overrides) -> argparse.Namespace:
    """The scene's options with their defaults, overridden by keyword arguments."""
    parser = argparse.ArgumentParser(prog=f"sdfdem run {scene.name}")
    scene.add_arguments(parser)
    options = parser.parse_args([])
    for key, value in overrides.items():
        if not hasattr(options, key):
            raise InputError(f"scene {scene.name!r} has no option {key!r}; it has {sorted(vars(options))}")
        setattr(options, key, value)
    return options


def _progress_bar(total_steps: int, dt: float, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # progress is a convenience; run without it
        return None
    return tqdm(total=total_steps, unit="step", unit_scale=True, dynamic_ncols=True, file=sys.stderr,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} steps [{elapsed}<{remaining}, {rate_fmt}] {postfix}")


def run_scene(scene: Scene, options: argparse.Namespace, *, device=None, steps: int | None = None,
              sim_time: float | None = None, json_path: str | None = None, png_path: str | None = None,
              progress: bool | None = None, usd_path: str | None = None, usd_every_steps: int | None = None,
              usd_every_time: float | None = None, usd_velocities: bool = False) -> dict:
    """Build and run ``scene``; return its metrics (also written to ``json_path``).

    Args:
        scene: the scene object.
        options: the scene's options (see :func:`option_defaults`).
        device: Warp device name; None picks the first GPU if any, else the CPU.
        steps / sim_time: run length in steps or simulated seconds (default: the scene's).
        json_path: where to write the metrics as JSON.
        png_path: where to write the scene's picture(s).
        progress: show a progress bar (default: when stderr is a terminal).
        usd_path: stream the run to this USD stage (see :mod:`sdfdem.usd_output`), one frame every
            ``usd_every_steps`` steps or ``usd_every_time`` seconds (default: the scene's sample
            interval); ``usd_velocities`` adds velocities and angular velocities.
    """
    dev = resolve_device(device)
    t0 = time.perf_counter()
    sim = scene.build(options, dev)
    wp.synchronize_device(dev)
    build_s = time.perf_counter() - t0
    if steps is not None and sim_time is not None:
        raise InputError("give either steps or time, not both")
    if sim_time is not None:
        if not math.isfinite(sim_time) or sim_time <= 0.0:
            raise InputError(f"time must be a positive number of seconds, got {sim_time!r}")
        steps = int(math.ceil(sim_time / sim.dt - 1e-9))
    stop_early = steps is None
    if steps is None:
        steps = scene.default_steps(options, sim)
    if int(steps) < 1:
        raise InputError(f"steps must be >= 1, got {steps!r}")
    steps = int(steps)
    interval = max(1, int(scene.sample_interval(options, sim)))
    recorder = None
    if usd_path:
        from .usd_output import UsdRecorder

        if usd_every_steps is None and usd_every_time is None:
            usd_every_steps = interval
        recorder = UsdRecorder(usd_path, sim, every_steps=usd_every_steps, every_time=usd_every_time,
                               velocities=usd_velocities)
    bar = _progress_bar(steps, sim.dt, sys.stderr.isatty() if progress is None else progress)
    scene.sample(sim)
    t1 = time.perf_counter()
    first_chunk_s = None
    done = 0
    next_sample = interval
    try:
        if recorder is not None:
            recorder.record()
        while done < steps:
            chunk = min(next_sample - done, steps - done)
            if recorder is not None:
                chunk = min(chunk, recorder.steps_to_next())
            scene.before_chunk(sim)
            sim.step(chunk)
            done += chunk
            if recorder is not None and recorder.due():
                recorder.record()
            if done < next_sample and done < steps:
                continue
            next_sample += interval
            scene.sample(sim)
            if first_chunk_s is None:
                first_chunk_s = time.perf_counter() - t1  # includes kernel compilation and graph capture
            if bar is not None:
                bar.update(done - bar.n)
                bar.set_postfix_str(f"t={sim.time:.4g} s")
            if stop_early and scene.finished(sim):
                break
    finally:  # also on errors and Ctrl-C: the stage keeps every frame recorded so far
        if bar is not None:
            bar.close()
        if recorder is not None:
            recorder.close()
    wp.synchronize_device(dev)
    run_s = time.perf_counter() - t1
    metrics = {
        "scene": scene.name,
        "options": {k: v for k, v in vars(options).items()},
        **sim.summary(),
        "wall_time_s": run_s,
        "build_time_s": build_s,
        "first_chunk_s": first_chunk_s,
        "steps_per_s": done / run_s if run_s > 0 else None,
        "steps_run": done,
        "platform": _platform(dev),
    }
    if recorder is not None:
        metrics["usd"] = {"path": os.path.abspath(usd_path), "frames": recorder.frames_written,
                          "every_steps": recorder.every_steps, "frames_per_chunk": recorder.frames_per_chunk}
    metrics.update(scene.finish(sim))
    if json_path:
        write_json(json_path, metrics)
    if png_path:
        try:
            scene.plot(metrics, png_path)
        except ImportError as exc:
            warnings.warn(f"no picture written ({exc}); install matplotlib: pip install matplotlib", stacklevel=2)
    return metrics


def _platform(dev) -> dict:
    import platform

    info = {"python": platform.python_version(), "machine": platform.machine(), "cpu": _cpu_name(),
            "cpu_count": os.cpu_count()}
    if dev.is_cuda:
        info["gpu"] = dev.name
    return info


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_json(path: str, metrics: dict) -> None:
    """Write ``metrics`` as JSON (atomically). Arrays under the key ``_arrays`` (snapshots, meshes)
    go to a NumPy ``.npz`` file beside it, named like the JSON; :func:`read_json` joins them again."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    arrays = metrics.get("_arrays")
    body = {k: v for k, v in metrics.items() if k != "_arrays"}
    if arrays:
        npz = os.path.splitext(path)[0] + ".npz"
        with open(npz + ".tmp", "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(npz + ".tmp", npz)
        body["arrays_file"] = os.path.basename(npz)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(_jsonable(body), f, indent=1)
    os.replace(tmp, path)


def read_json(path: str) -> dict:
    """Metrics written by :func:`write_json`, with their ``_arrays`` when the ``.npz`` is there."""
    with open(path) as f:
        metrics = json.load(f)
    npz = os.path.join(os.path.dirname(os.path.abspath(path)), metrics.get("arrays_file") or "")
    if metrics.get("arrays_file") and os.path.isfile(npz):
        with np.load(npz) as data:
            metrics["_arrays"] = {k: data[k] for k in data.files}
    return metrics
