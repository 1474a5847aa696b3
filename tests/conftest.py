import os
import sys

import pytest
import warp as wp

wp.config.quiet = True
sys.path.insert(0, os.path.dirname(__file__))

DEVICES = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param
