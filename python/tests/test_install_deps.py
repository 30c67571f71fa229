""".ci/install-deps with stubbed dpkg-query, apt-get and id (nothing is installed): a ParaView
that conflicts with libvtk9-dev is named with the two ways on, before apt-get installs anything."""
import os
import pathlib
import subprocess
import tempfile

SCRIPT = pathlib.Path(__file__).resolve().parents[2] / ".ci" / "install-deps"


def _run(installed, sim_fails=False, args=""):
    """The script's main with `installed` packages; returns (status, stderr, apt-get calls)."""
    stubs = f"""
dpkg-query() {{ case " {' '.join(installed)} " in *" ${{@: -1}} "*) echo -n "install ok installed";; *) return 1;; esac; }}
apt-get() {{
  echo "apt-get $*" >> "$APT_LOG"
  if [ "$1 $2" = "install -s" ] && [ {int(sim_fails)} = 1 ]; then
    echo "The following packages have unmet dependencies:"
    echo " libvtk9-dev : Conflicts: paraview-dev but 5.11 is to be installed"
    return 100
  fi
}}
id() {{ echo 0; }}
"""
    with tempfile.TemporaryDirectory() as d:
        log = pathlib.Path(d) / "apt.log"
        log.touch()
        p = subprocess.run(["bash", "-c", f"{stubs}\nsource '{SCRIPT}'\nmain {args}"], capture_output=True,
                           text=True, env=dict(os.environ, APT_LOG=str(log)), timeout=60)
        calls = log.read_text().splitlines()
    return p.returncode, p.stderr, calls


def test_an_installed_paraview_stops_before_apt_with_the_two_choices():
    rc, err, calls = _run(["cmake", "paraview"])
    assert rc == 1
    assert "cannot install libvtk9-dev" in err and "paraview is installed" in err
    assert "apt-get remove paraview python3-paraview" in err  # choice 1
    assert "--no-vtk" in err and "cmake --preset novtk" in err  # choice 2
    assert not [c for c in calls if c.startswith("apt-get install -y")]


def test_a_conflict_that_apt_reports_is_named_too():
    rc, err, calls = _run(["cmake"], sim_fails=True)
    assert rc == 1 and "Conflicts: paraview-dev" in err
    assert calls == ["apt-get install -s --no-install-recommends libvtk9-dev"]


def test_without_a_conflict_the_missing_packages_are_installed():
    rc, err, calls = _run(["cmake"])
    assert rc == 0, err
    install = [c for c in calls if c.startswith("apt-get install -y")]
    assert len(install) == 1 and " libvtk9-dev" in install[0] and " zlib1g-dev" in install[0]


def test_no_vtk_installs_the_rest_beside_paraview():
    rc, err, calls = _run(["paraview"], args="--no-vtk")
    assert rc == 0, err
    install = [c for c in calls if c.startswith("apt-get install -y")]
    assert len(install) == 1 and "libvtk9-dev" not in install[0] and " cmake" in install[0]
