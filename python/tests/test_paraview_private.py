"""tools/paraview-private with stubbed apt-get and dpkg (nothing is downloaded or installed): it
takes the packages apt would install, unpacks each into the prefix and writes pvpython/pvbatch
wrappers that run that ParaView with its libraries and Python modules first."""
import os
import pathlib
import subprocess

SCRIPT = pathlib.Path(__file__).resolve().parents[2] / "tools" / "paraview-private"

# apt-get -s: what apt would do for paraview python3-paraview (it would also remove libvtk9-dev);
# apt-get download NAME...: a .deb per name; dpkg -x DEB DIR: DEB's files into DIR (here a
# ParaView whose pvpython/pvbatch print their environment).
APT_GET = """#!/bin/sh
echo "apt-get $*" >> "$STUB_LOG"
if [ "$1" = "-s" ]; then
  [ -n "$STUB_NOTHING" ] && exit 0
  [ -n "$STUB_UNRESOLVED" ] && { echo "E: Unable to locate package paraview"; exit 100; }
  echo "Remv libvtk9-dev [9.1.0]"
  echo "Inst libqt5help5 (5.15.8-2 Debian:12 [amd64])"
  echo "Inst paraview (5.11.0+dfsg-1+b1 Debian:12 [amd64])"
  echo "Inst python3-paraview (5.11.0+dfsg-1+b1 Debian:12 [amd64])"
  echo "Conf paraview (5.11.0+dfsg-1+b1 Debian:12 [amd64])"
elif [ "$1" = "download" ]; then
  shift
  for p in "$@"; do echo "$p" > "${p}_1_amd64.deb"; done
fi
"""
DPKG = """#!/bin/sh
echo "dpkg $*" >> "$STUB_LOG"
[ "$1" = "-x" ] || exit 1
name=$(cat "$2")
mkdir -p "$3/usr/lib/x86_64-linux-gnu/paraview-5.11" "$3/usr/bin" "$3/usr/lib/python3/dist-packages"
if [ "$name" = paraview ]; then
  for exe in pvpython3.11 pvbatch3.11; do
    printf '#!/bin/sh\\necho "$0|$LD_LIBRARY_PATH|$PYTHONPATH|$*"\\n' > "$3/usr/bin/$exe"
    chmod +x "$3/usr/bin/$exe"
  done
fi
"""


def _run(tmp_path, args=(), **env):
    stubs = tmp_path / "stubs"
    stubs.mkdir(exist_ok=True)
    for name, text in (("apt-get", APT_GET), ("dpkg", DPKG)):
        (stubs / name).write_text(text)
        (stubs / name).chmod(0o755)
    log = tmp_path / "calls.log"
    log.write_text("")
    e = dict(os.environ, PATH=f"{stubs}:{os.environ['PATH']}", STUB_LOG=str(log), **env)
    e.pop("LD_LIBRARY_PATH", None)
    e.pop("PYTHONPATH", None)
    p = subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True, env=e, timeout=60)
    return p, log.read_text().splitlines()


def test_the_packages_apt_would_install_are_unpacked_and_wrapped(tmp_path):
    prefix = tmp_path / "pv"
    p, calls = _run(tmp_path, [str(prefix)])
    assert p.returncode == 0, p.stderr
    assert "apt-get download libqt5help5 paraview python3-paraview" in calls  # not libvtk9-dev, no Conf
    assert sorted(c for c in calls if c.startswith("dpkg")) == sorted(
        f"dpkg -x {prefix}/debs/{n}_1_amd64.deb {prefix}/root" for n in ("libqt5help5", "paraview", "python3-paraview"))
    assert not [c for c in calls if c.startswith("apt-get install ") or c.startswith("dpkg -i")]
    root = prefix / "root"
    lib = f"{root}/usr/lib/x86_64-linux-gnu"
    for name in ("pvpython", "pvbatch"):
        r = subprocess.run([str(prefix / "bin" / name), "a.py", "--x"], capture_output=True, text=True,
                           env=dict(os.environ, LD_LIBRARY_PATH="/elsewhere", PYTHONPATH="/mine"))
        exe, ld, py, args = r.stdout.strip().split("|")
        assert exe == f"{root}/usr/bin/{name}3.11" and args == "a.py --x"
        assert ld == f"{lib}:{lib}/paraview-5.11:/elsewhere"  # its libraries first
        assert py == f"{root}/usr/lib/python3/dist-packages:/mine"
    assert "ParaView" in p.stdout and str(prefix / "bin" / "pvbatch") in p.stdout


def test_bad_arguments_and_an_unresolvable_or_installed_paraview_are_named(tmp_path):
    p, calls = _run(tmp_path, ["--help"])
    assert p.returncode == 2 and "usage: tools/paraview-private [PREFIX]" in p.stderr and not calls
    p, calls = _run(tmp_path, [str(tmp_path / "pv")], STUB_UNRESOLVED="1")
    assert p.returncode == 1 and "cannot resolve paraview" in p.stderr and "Unable to locate" in p.stderr
    assert not [c for c in calls if "download" in c]
    p, _ = _run(tmp_path, [str(tmp_path / "pv")], STUB_NOTHING="1")
    assert p.returncode == 1 and "already installed" in p.stderr
