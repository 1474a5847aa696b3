"""Shared fixtures and the ``slow`` marker.

``pytest`` runs the quick set: tests marked ``@pytest.mark.slow`` (long simulations, subprocesses, the examples)
are deselected unless ``--runslow`` is given or ``WARPNET_RUNSLOW=1`` is set; CI (``.ci/run``) runs them all. An
explicit ``-m`` expression (``pytest -m slow``) selects by itself. A case of the hostile-input catalogue with
``slow=True`` gets the marker too.
"""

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


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", help="run the tests marked slow too (what CI runs)")


def _slow(item) -> bool:
    if item.get_closest_marker("slow") is not None:
        return True
    case = getattr(item, "callspec", None) and item.callspec.params.get("case")
    return bool(getattr(case, "slow", False))  # a hostile-input catalogue case (tests/hostile_core.py)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if _slow(item) and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.slow)
    if config.getoption("--runslow") or os.environ.get("WARPNET_RUNSLOW") == "1" or config.option.markexpr:
        return
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item.get_closest_marker("slow") is None]
