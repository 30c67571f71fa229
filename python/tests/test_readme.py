"""The examples of README.md and docs/python.md work as written: the Python blocks of each run, in
order and in one namespace per file, in a scratch directory; in the README's shell blocks every `tillsim` command line uses a subcommand and
options the program knows, every preset exists, and every script named is in the repository."""
import json
import os
import pathlib
import re
import shlex
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS_PYTHON = ROOT / "docs" / "python.md"
# The header of a run log as the README lists it (docs/outputs.md).
RUN_LOG_COLUMNS = ["step[-]", "t[s]", "ke_trans[J]", "ke_rot[J]", "wall_z[m]", "wall_vz[m/s]", "wall_force[N]",
                   "wall_stress[Pa]", "porosity[-]", "coordination[-]", "fluid_sweeps[-]", "fluid_residual[-]",
                   "wall_s_per_step[s]"]


def blocks(lang, path=README):
    return re.findall(r"^```" + lang + r"\n(.*?)^```", path.read_text(), re.M | re.S)


def need_tillsim():
    """The examples run the program: TILLSIM_BIN (ctest sets it)."""
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it): the examples run the tillsim program")


def shell_commands():
    """Each command of the shell blocks as a word list (comments dropped, `&&` chains split)."""
    for code in blocks("sh"):
        for line in code.splitlines():
            for part in re.split(r"&&", line):
                words = shlex.split(part, comments=True)
                if words:
                    yield words


def test_readme_has_examples():
    assert len(blocks("python")) >= 4 and len(list(shell_commands())) >= 8


def run_blocks(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if not os.path.isfile(os.environ.get("TILLSIM_BIN", "")):  # the sweep's script names the program
        (tmp_path / "tillsim").write_text("#!/bin/sh\n")
        monkeypatch.setenv("TILLSIM_BIN", str(tmp_path / "tillsim"))
    (tmp_path / "python").symlink_to(ROOT / "python")  # the first block's sys.path.insert(0, "python")
    ns = {}
    for k, code in enumerate(blocks("python", path)):
        # The reading example opens a snapshot of a finished run: a snapshot has the layout of the
        # input it was run from, so the input written by the first example stands in for it.
        for snap in re.findall(r'"(output/([A-Za-z0-9_.-]+)\.output\d+\.bin)"', code):
            if not os.path.exists(snap[0]):
                os.makedirs("output", exist_ok=True)
                shutil.copy(f"input/{snap[1]}.bin", snap[0])
        for log in re.findall(r'"(output/[A-Za-z0-9_.-]+\.log\.tsv)"', code):  # a run log of two rows
            os.makedirs("output", exist_ok=True)
            with open(log, "w") as f:
                f.write("\t".join(RUN_LOG_COLUMNS) + "\n")
                f.write("\t".join(["0", "0"] + ["1"] * (len(RUN_LOG_COLUMNS) - 2)) + "\n")
                f.write("\t".join(["200", "0.01"] + ["2"] * (len(RUN_LOG_COLUMNS) - 2)) + "\n")
        exec(compile(code, f"{path.name}, Python example {k + 1}", "exec"), ns)
    return ns


def test_readme_python_examples_run(tmp_path, monkeypatch):
    need_tillsim()
    ns = run_blocks(README, tmp_path, monkeypatch)
    assert os.path.exists("input/mybox.bin")
    assert ns["s"]["grains/x"].shape == (1500, 3)
    assert len(ns["sw"].tasks) == 6 and len(json.load(open("input/grad.sweep.json"))["tasks"]) == 6
    assert os.path.exists("grad.sbatch")
    assert "#SBATCH --array=0-1" in open("grad-gpu.sbatch").read().splitlines()
    assert ns["log"]["step"].tolist() == [0, 200] and os.path.exists("figures/mybox_log.png")
    ns["sim"].write("input/mybox-fluid.bin")  # the pore-water settings make a valid input too
    assert "fluid/grid" in ns["tf"].read("input/mybox-fluid.bin")
    # the workflow: three stages ran, each from the last snapshot of the one before
    from tillsim.run import snapshot_paths
    assert all(len(snapshot_paths(n)) >= 2 for n in ("tiny", "tiny-consolidate", "tiny-shear"))
    assert int(ns["tf"].read(snapshot_paths("tiny-shear")[-1])["fluid/enabled"]) == 1
    assert os.path.exists("output/figures/tiny-stress_strain.png")
    assert os.path.exists("input/liggghts_packing.bin")


def test_docs_python_examples_run(tmp_path, monkeypatch):
    need_tillsim()
    assert len(blocks("python", DOCS_PYTHON)) >= 1
    ns = run_blocks(DOCS_PYTHON, tmp_path, monkeypatch)
    assert len(ns["phi"].value) == 5 and len(ns["t"]) == 3
    assert [r["state"] for r in ns["sw"].status()] == ["finished"] * 3
    assert "#SBATCH --array=0-1" in open("ens.sbatch").read().splitlines()


def test_readme_tillsim_command_lines_use_known_options():
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    lines = [w[1:] for w in shell_commands() if w[0].endswith("bin/tillsim")]
    assert len(lines) >= 6
    for args in lines:
        r = subprocess.run([exe, args[0], "--help"], capture_output=True, text=True)
        assert r.returncode == 0, (args, r.stderr)
        for a in args[1:]:
            if a.startswith("--"):
                assert re.search(r"(^|\s)" + re.escape(a.split("=")[0]) + r"\b", r.stdout), (args, a)


def test_readme_presets_and_scripts_exist():
    presets = json.load(open(ROOT / "CMakePresets.json"))
    names = {kind: {p["name"] for p in presets.get(kind + "Presets", [])} for kind in ("configure", "build", "test")}
    used = 0
    for w in shell_commands():
        if w[0] in ("cmake", "ctest") and "--preset" in w:
            kind = "test" if w[0] == "ctest" else ("build" if "--build" in w else "configure")
            assert w[w.index("--preset") + 1] in names[kind], w
            used += 1
        for word in w:
            if re.match(r"^(python|\.ci|tools)/", word):
                assert (ROOT / word).exists(), word
    assert used >= 3
