"""Scenes: the base class, their options, and the JSON/NPZ files runs are written to.

A scene (a module in ``scenes/``, registered in ``sdfdem.scenes``) subclasses :class:`Scene`: it
declares its options, builds a :class:`~sdfdem.Simulator`, samples its own metrics while the run
goes, and returns them at the end. :func:`sdfdem.runner.run_scene` drives it.
"""

from __future__ import annotations

import argparse
import json
import math
import os

import numpy as np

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

    def reanalyse(self, metrics: dict) -> dict:
        """The scene's metrics recomputed by this version's analysis from a finished run's saved
        arrays (``metrics`` as :func:`read_json` returns it); the rest of ``metrics`` is kept."""
        raise InputError(f"scene {self.name!r} has no analysis to redo from saved arrays")

    def plot(self, metrics: dict, path: str) -> None:
        """Write the scene's PNG(s) from ``metrics`` to ``path``."""

    def state_dict(self) -> tuple[dict, dict]:
        """The scene's own host-side state for a checkpoint: (JSON-able dict, dict of arrays)."""
        return {}, {}

    def load_state_dict(self, state: dict, arrays: dict) -> None:
        """Restore what :meth:`state_dict` returned (after :meth:`build`, before stepping on)."""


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


def platform_info(dev) -> dict:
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
