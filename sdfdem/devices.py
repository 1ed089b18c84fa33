"""Resolving a user's device string to a Warp device, with errors that say what exists."""

from __future__ import annotations

import os
import sys
import tempfile

import warp as wp

from .errors import DeviceError

#: What Warp's native library prints on a machine without a CUDA driver (to the process's stderr,
#: beside Python's ``sys.stderr``): expected on a CPU-only machine, so ``quiet_warp`` drops it.
CUDA_DRIVER_NOTICE = "Could not find or load the NVIDIA CUDA driver"


def quiet_warp() -> None:
    """Silence Warp's start-up banner, its module-load messages and its native library's notice that
    no CUDA driver was found, and initialise Warp; any other warning or error still shows."""
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True  # older Warp releases
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no file descriptor 2 (an embedded interpreter): nothing to filter
        wp.init()
        return
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        caught.seek(0)
        text = caught.read().decode(errors="replace")
    for line in text.splitlines():
        if CUDA_DRIVER_NOTICE not in line:
            print(line, file=sys.stderr)


def available_devices() -> list[str]:
    """Aliases of the Warp devices on this machine, e.g. ``["cpu", "cuda:0"]``."""
    wp.init()
    return [d.alias for d in wp.get_devices()]


def resolve_device(device: str | None) -> wp.Device:
    """Return the Warp device for ``device``.

    Args:
        device: ``"cpu"``, ``"cuda"`` (the first GPU), ``"cuda:N"``, or ``None`` / ``"auto"`` for the
            first GPU when there is one and the CPU otherwise.

    Raises:
        DeviceError: the device is unknown or absent on this machine.
    """
    if isinstance(device, wp.Device):
        return device
    wp.init()
    names = available_devices()
    if device is None or device == "auto":
        return wp.get_device("cuda:0" if "cuda:0" in names else "cpu")
    if not isinstance(device, str):
        raise DeviceError(f"device must be a string such as 'cpu' or 'cuda:0', got {device!r}")
    name = "cuda:0" if device == "cuda" else device
    if name.startswith("cuda") and not any(n.startswith("cuda") for n in names):
        raise DeviceError(
            f"device {device!r} was requested but this machine has no usable CUDA GPU "
            f"(Warp sees only {names}); run with device='cpu' (CLI: --device cpu) or on a machine with a GPU"
        )
    if name not in names:
        raise DeviceError(f"unknown device {device!r}; this machine has {names} (or use 'auto')")
    return wp.get_device(name)
