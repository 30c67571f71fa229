"""The seed's two experiments end to end in --small mode on the CPU (python/experiments/)."""
import json
import os
import pathlib
import sys

import pytest

EXP = pathlib.Path(__file__).resolve().parents[1] / "experiments"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it): the experiments need the tillsim program")
    sys.path.insert(0, str(EXP))
    cwd = os.getcwd()
    d = tmp_path_factory.mktemp("experiments")
    yield d, exe
    os.chdir(cwd)


def test_shear_margin_small(workdir):
    d, exe = workdir
    import shear_margin
    out = shear_margin.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                             "--workdir", str(d)])
    names = {os.path.basename(p) for p in out}
    for stem in ("fig2", "stress_strain", "porosity_time", "profiles"):
        assert f"shear_margin_small-{stem}.png" in names and f"shear_margin_small-{stem}.pdf" in names
    summ = json.load(open(d / "output" / "figures" / "shear_margin_small-summary.txt"))
    assert summ["fluid"] is True and summ["grains"] == 300
    assert 0 < summ["shear_zone_thickness_m"] <= 0.2
    assert 0 <= summ["porosity_contrast"] < 0.5


def test_pressure_gradient_small(workdir):
    d, exe = workdir  # reuses the consolidated packing of test_shear_margin_small when it ran first
    import pressure_gradient
    out = pressure_gradient.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                                  "--workdir", str(d), "--gradients", "0,30000", "--t-shear", "0.3"])
    names = {os.path.basename(p) for p in out}
    assert {"pressure_gradient_small-fig3.png", "pressure_gradient_small-fig3.pdf",
            "pressure_gradient_small-table.txt"} <= names
    rows = json.load(open(d / "output" / "figures" / "pressure_gradient_small-table.json"))
    assert [r["gradient_magnitude"] for r in rows] == [0.0, 30000.0]
    assert all(r["fluid"] for r in rows)
    # eq. 6: the large gradient mobilises more grains than none
    assert rows[1]["mobilised_fraction_last"] > rows[0]["mobilised_fraction_last"]
    lines = open(d / "output" / "figures" / "pressure_gradient_small-table.txt").read().splitlines()
    assert lines[1].startswith("gradient_magnitude") and len(lines) == 4
