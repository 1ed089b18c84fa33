"""Shared fixtures: every test that takes ``device`` runs on the CPU and, where present, on CUDA."""

from __future__ import annotations

import os
import sys

import pytest
import warp as wp

sys.path.insert(0, os.path.dirname(__file__))  # tests/reference.py

from sdfdem.devices import quiet_warp  # noqa: E402

quiet_warp()
wp.init()

DEVICES = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


def pytest_generate_tests(metafunc):
    if "device" in metafunc.fixturenames:
        metafunc.parametrize("device", DEVICES)


@pytest.fixture
def cuda_device():
    if not wp.is_cuda_available():
        pytest.skip("needs a CUDA GPU (none on this machine); the CPU variants of these tests ran")
    return "cuda:0"
