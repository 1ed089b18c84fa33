"""Run results on disk: a JSON of the run's metrics with its arrays in a NumPy ``.npz`` beside it,
and the platform facts stamped into every result."""

from __future__ import annotations

import json
import math
import os
import zipfile

import numpy as np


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


def jsonable(value):
    """``value`` with NumPy arrays and scalars as JSON types (non-finite floats as null)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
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
        json.dump(jsonable(body), f, indent=1)
    os.replace(tmp, path)


def read_json(path: str) -> dict:
    """Metrics written by :func:`write_json`, with their ``_arrays`` when the ``.npz`` is there.

    Raises:
        InputError: the file is missing, not JSON, not a JSON object, or its arrays file is broken.
    """
    from ..errors import InputError

    try:
        with open(path) as f:
            metrics = json.load(f)
    except FileNotFoundError:
        raise InputError(f"{path!r} does not exist") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path!r} is not a JSON file written by sdfdem ({type(exc).__name__})") from None
    if not isinstance(metrics, dict):
        raise InputError(f"{path!r} holds a JSON {type(metrics).__name__}, not the metrics of an sdfdem run")
    name = metrics.get("arrays_file")
    npz = os.path.join(os.path.dirname(os.path.abspath(path)), name if isinstance(name, str) else "")
    if name and os.path.isfile(npz):
        try:
            with np.load(npz, allow_pickle=False) as data:
                metrics["_arrays"] = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(f"the arrays file {npz!r} of {path!r} is unreadable ({type(exc).__name__}); "
                             "rerun the scene to write it again") from None
    return metrics
