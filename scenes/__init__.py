"""Runnable scenes (installed as ``sdfdem.scenes``): ``sdfdem run NAME`` or :func:`sdfdem.run`."""

from __future__ import annotations

import importlib

from sdfdem.errors import InputError

#: scene name -> module that defines ``SCENE``
_MODULES = {
    "collision": "sdfdem.scenes.collision",
    "hopper": "sdfdem.scenes.hopper",
}


def names() -> list[str]:
    return sorted(_MODULES)


def get_scene(name: str):
    """The scene object registered under ``name``."""
    if name not in _MODULES:
        raise InputError(f"unknown scene {name!r}; scenes are {names()}")
    return importlib.import_module(_MODULES[name]).SCENE
