"""Test configuration: every test that takes ``device`` runs on the CPU, and on CUDA too when a
GPU is present (same test functions)."""

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))

from gouge_warp.device import init_warp  # noqa: E402

init_warp()

import warp as wp  # noqa: E402

DEVICES = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])
if os.environ.get("GOUGE_WARP_TEST_DEVICES"):
    DEVICES = os.environ["GOUGE_WARP_TEST_DEVICES"].split(",")


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param
