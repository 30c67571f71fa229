"""Make the in-tree package importable without installing it (PYTHONPATH=python also works)."""
import pathlib
import sys

_PY = pathlib.Path(__file__).resolve().parents[1]
if str(_PY) not in sys.path:
    sys.path.insert(0, str(_PY))
