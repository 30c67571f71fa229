"""python/examples/: the README's quick-start example comes to rest and stops on the rest criterion
(a soak test: ~2000 grains, minutes on one CPU core; run with --soak)."""
import os
import pathlib
import sys

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.soak
def test_the_consolidation_example_stops_at_rest(tmp_path):
    """The consolidation ends on the engine's stop criterion (strain rate and the rest tests), well
    before its t_end of 1 s; the example as it was (undamped contacts, a wall as heavy as the packing)
    ran to t_end with the wall still ringing."""
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it): the example runs the tillsim program")
    sys.path.insert(0, str(EXAMPLES))
    import consolidation
    cwd = os.getcwd()
    try:
        status = consolidation.main(["--backend", "cpu", "--threads", "1", "--tillsim", exe, "--workdir", str(tmp_path)])
    finally:
        os.chdir(cwd)
    assert status["state"] == "finished (strain rate)"
    assert float(status["time"]) < 0.6  # of t_end = 1 s (it stops at 0.45 s)
