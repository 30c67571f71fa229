"""The command line: --version, --threads, the defaults in every subcommand's --help, the number
formatting of `tillsim info` and the run's first line."""
import os
import re
import subprocess

import pytest

from tillsim.builder import Simulation


def _exe():
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    return exe


def _tillsim(*args, env=None):
    return subprocess.run([_exe(), *args], capture_output=True, text=True, env=env, timeout=120)


def _sim(tmp_path, dt=None):
    os.chdir(tmp_path)
    sim = Simulation("cli")
    sim.set_domain(length=(0.1, 0.1, 0.1))
    sim.add_random_grains(6, radius_mean=0.01, seed=4)
    sim.set_time(t_end=0.002, file_dt=0.001, dt=dt)
    return sim.write()


def test_version_names_the_project_version():
    p = _tillsim("--version")
    assert p.returncode == 0, p.stderr
    assert re.fullmatch(r"tillsim \d+\.\d+\.\d+( \(\S+\))?; VTK output (on|off), CUDA backend (on|off)\n",
                        p.stdout), p.stdout


SUBCOMMANDS = ("run", "info", "vtk", "schema", "bench")


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_help_shows_the_default_of_every_option_with_a_value(sub):
    p = _tillsim(sub, "--help")
    assert p.returncode == 0, p.stderr
    # "  --name TYPE[:CHECK]=DEFAULT" for options with a value; flags have no TYPE; REQUIRED ones no default
    for line in p.stdout.splitlines():
        # "--name TYPE:CHECK=DEFAULT", then two or more spaces before the description (a check may hold spaces)
        m = re.match(r"\s+(--[\w-]+) ([A-Z]+)(?![a-z])(.*?)(?:\s{2,}|$)", line)
        if not m or "REQUIRED" in (m.group(2), m.group(3)):
            continue
        assert "=" in m.group(3), f"tillsim {sub} --help: {m.group(1)} shows no default: {line.strip()}"
    assert "=[]" not in p.stdout  # a required positional shows no empty default


def test_threads_reach_the_cpu_backend(tmp_path):
    path = _sim(tmp_path)
    help_text = _tillsim("run", "--help").stdout
    assert re.search(r"--threads INT\S*=0", help_text), help_text
    env = dict(os.environ, OMP_NUM_THREADS="1")  # the option, not the environment, decides
    p = _tillsim("run", path, "--backend", "cpu", "--threads", "3", "--log-every", "0", env=env)
    assert p.returncode == 0, p.stderr
    first = p.stderr.splitlines()[0]
    assert "backend cpu (3 OpenMP threads)" in first, first
    assert "CPU backend" not in first  # said once
    bad = _tillsim("run", path, "--threads", "-1")
    assert bad.returncode != 0 and "--threads" in bad.stderr


def test_info_prints_numbers_in_general_format(tmp_path):
    path = _sim(tmp_path, dt=1.3046e-06)
    p = _tillsim("info", path)
    assert p.returncode == 0, p.stderr
    assert "dt = 1.3046e-06 s" in p.stdout, p.stdout
    assert "plane at z = 0 m" in p.stdout, p.stdout
    assert "0.000000" not in p.stdout, p.stdout  # no fixed-point %f anywhere


def _help_entry(text, option):
    """The description of option in a --help text (its line and the continuation lines below it)."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if re.match(r"\s+" + re.escape(option) + r"\b", line):
            out = [line]
            for more in lines[i + 1:]:
                if re.match(r"\s+-", more) or not more.strip():
                    break
                out.append(more)
            return " ".join(s.strip() for s in out)
    raise AssertionError(f"{option} is not in the help: {text}")


def test_run_help_names_every_file_of_a_run_that_the_options_touch():
    text = _tillsim("run", "--help").stdout
    output_dir = _help_entry(text, "--output-dir")
    for what in ("snapshots", "status", "run log", "lock"):
        assert what in output_dir, output_dir
    overwrite = _help_entry(text, "--overwrite")
    for what in ("snapshots", "status", "run log", "crash", "VTK"):  # what claim_run_outputs removes
        assert what in overwrite, overwrite


def test_info_states_the_whole_stop_criterion_and_whole_sweep_counts(tmp_path):
    os.chdir(tmp_path)
    sim = Simulation("cli")
    sim.set_domain(length=(0.1, 0.1, 0.1))
    sim.add_random_grains(6, radius_mean=0.01, seed=4)
    sim.set_top_wall("stress", sigma0=1e3)
    sim.set_fluid(grid=(3, 3, 3), eta=2.08e-7)
    sim.set_stop(rate=1e-3, hold_time=0.01)
    sim.set_time(t_end=0.002, file_dt=0.001)
    p = _tillsim("info", sim.write())
    assert p.returncode == 0, p.stderr
    stop = next(line for line in p.stdout.splitlines() if line.startswith("stop "))
    # the rest tests (docs/physics.md) are part of the criterion, with the run's factors
    assert "at rest" in stop and "--stop-wall-factor" in stop and "--stop-grain-factor" in stop, stop
    derived = next(line for line in p.stdout.splitlines() if line.startswith("fluid derived"))
    counts = re.findall(r"~(\S+) sweeps", derived)
    assert len(counts) == 2, derived
    assert all(re.fullmatch(r"\d+", c) for c in counts), derived  # an estimate in whole sweeps


def test_info_states_the_top_walls_friction(tmp_path):
    """The top wall line gives the wall's Coulomb coefficient: the grains' without walls/top/mu, else
    its own (0: frictionless)."""
    os.chdir(tmp_path)
    sim = Simulation("wmu")
    sim.set_domain(length=(0.1, 0.1, 0.1))
    sim.add_random_grains(6, radius_mean=0.01, seed=4)
    sim.set_material(E=7e8, mu=0.4, rho_s=2600.0)
    sim.set_time(t_end=0.002, file_dt=0.001)
    lines = {}
    for mu in (None, 0.0, 0.25):
        sim.set_top_wall("stress", sigma0=1e3, mu=mu)
        p = _tillsim("info", sim.write())
        assert p.returncode == 0, p.stderr
        lines[mu] = next(line for line in p.stdout.splitlines() if line.startswith("top wall "))
    assert "friction mu = 0.4 (the grains')" in lines[None], lines[None]
    assert "friction mu = 0 (frictionless)" in lines[0.0], lines[0.0]
    assert lines[0.25].endswith("friction mu = 0.25"), lines[0.25]
