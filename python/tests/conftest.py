"""Make the in-tree package importable without installing it (PYTHONPATH=python also works)."""
import pathlib
import sys

_PY = pathlib.Path(__file__).resolve().parents[1]
if str(_PY) not in sys.path:
    sys.path.insert(0, str(_PY))


def pytest_addoption(parser):
    parser.addoption("--soak", action="store_true", help="also run the long randomised soak tests (marker soak)")


def pytest_configure(config):
    config.addinivalue_line("markers", "soak: a long randomised test, run only with --soak")


def pytest_collection_modifyitems(config, items):
    import pytest
    if config.getoption("--soak"):
        return
    skip = pytest.mark.skip(reason="a soak test: run with --soak")
    for item in items:
        if "soak" in item.keywords:
            item.add_marker(skip)
