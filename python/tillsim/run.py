"""Running the ``tillsim`` program from Python.

    from tillsim.run import run, continue_run
    run("input/shear.bin", backend="cpu")            # streams the progress lines to stderr
    continue_run("shear", t_end=20.0)                  # from output/shear.outputNNNNN.bin (the last one)

``run`` raises ``RunError`` (a ``RuntimeError``) carrying the program's exit code and its last
message when the program fails (exit code 2: bad input, snapshots of an earlier run of the name in
the way, or another run of the name writing to the folder; 3: the run failed).  The program is found
from the ``tillsim`` argument, else the environment variable ``TILLSIM_BIN``, else the build
folders of the repository (``build/bin``, ``build-ci/bin``, ``build-cpu/bin``, ...), else ``tillsim`` on the PATH.
"""

import glob
import math
import os
import pathlib
import re
import shutil
import subprocess
import sys

__all__ = ["RunError", "find_tillsim", "run", "run_command", "run_ensemble", "continue_run", "last_snapshot", "snapshot_paths",
           "read_status", "run_simulation"]

_ROOT = pathlib.Path(__file__).resolve().parents[2]
_BUILD_DIRS = ("build", "build-ci", "build-cpu", "build-gpu", "build-release", "build-py", "build-fluid",
               "build-cuda")
_SNAP_RE = re.compile(r"\.output(\d+)\.bin$")


class RunError(RuntimeError):
    """The tillsim program exited with a non-zero code; .returncode, .message (its last error lines)."""

    def __init__(self, cmd, returncode, message):
        self.cmd, self.returncode, self.message = list(cmd), returncode, message
        kind = {2: "refused the input", 3: "the run failed"}.get(returncode, "failed")
        super().__init__(f"tillsim {kind} (exit code {returncode}): {message or '(no message)'}")


def find_tillsim(tillsim=None):
    """Path of the tillsim program (see the module docstring); FileNotFoundError when there is none."""
    if tillsim is not None:
        p = shutil.which(str(tillsim)) or (str(tillsim) if os.path.isfile(str(tillsim)) else None)
        if p is None:
            raise FileNotFoundError(f"tillsim: the program {tillsim!s} does not exist")
        return p
    env = os.environ.get("TILLSIM_BIN")
    if env:
        if not os.path.isfile(env):
            raise FileNotFoundError(f"tillsim: TILLSIM_BIN={env} does not exist")
        return env
    for d in _BUILD_DIRS:
        p = _ROOT / d / "bin" / "tillsim"
        if p.is_file():
            return str(p)
    p = shutil.which("tillsim")
    if p:
        return p
    raise FileNotFoundError("tillsim: program not found; build it (cmake --preset release && cmake --build "
                            "--preset release), or pass tillsim=PATH, or set TILLSIM_BIN")


def _stream(cmd, quiet, cwd, env=None):
    """Run cmd, copying its stderr line by line to sys.stderr (unless quiet); (rc, stdout, tail of stderr)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd, bufsize=1,
                            env=env)
    tail = []
    try:
        for line in proc.stderr:
            if not quiet:
                sys.stderr.write(line)
                sys.stderr.flush()
            tail.append(line.rstrip("\n"))
            if len(tail) > 50:
                del tail[0]
        out = proc.stdout.read()
        rc = proc.wait()
    except BaseException:  # KeyboardInterrupt: let the program write its final snapshot, then go on
        proc.terminate()
        proc.wait()
        raise
    return rc, out, tail


def _message(tail, out):
    lines = [ln for ln in tail if ln.strip()]
    errs = [ln for ln in lines if "error" in ln.lower() or "fix the input" in ln or ln.startswith(("tillsim:", "/"))]
    pick = errs[-3:] if errs else lines[-3:]
    if not pick and out:
        pick = [ln for ln in out.splitlines() if ln.strip()][-3:]
    return " | ".join(pick)


EXIT_WALL_LIMIT = 75  # tillsim run stopped at --max-wall (incomplete: continue from the last snapshot)


def max_wall_args(max_wall):
    """``--max-wall S`` for the program (none for None); ValueError unless S > 0 seconds."""
    if max_wall is None:
        return []
    if isinstance(max_wall, bool) or not float(max_wall) > 0:
        raise ValueError(f"max_wall must be > 0 seconds, not {max_wall!r}")
    return ["--max-wall", repr(float(max_wall))]


# Extra arguments of a ``tillsim run`` that continues a simulation from its newest snapshot (its
# earlier outputs exist): the program's --continue (a finished run then returns at once).
CONTINUE_ARGS = ("--continue",)


NEIGHBOUR_LISTS = ("cells", "verlet")  # the CPU backend's contact searches (tillsim run --neighbour-list)


def neighbour_list_args(neighbour_list=None, skin=None):
    """``--neighbour-list NAME [--skin F]`` for the program (none for None: its default, the cell
    walk).  skin: the Verlet list's skin as a fraction of the largest grain diameter, in (0, 1]
    (None: the program's 0.1); only with neighbour_list='verlet' (the cell walk has none, and the
    program would take the flag and ignore it).  ValueError otherwise."""
    if neighbour_list is not None and neighbour_list not in NEIGHBOUR_LISTS:
        raise ValueError(f"neighbour_list must be 'cells' or 'verlet', not {neighbour_list!r}")
    args = [] if neighbour_list is None else ["--neighbour-list", neighbour_list]
    if skin is None:
        return args
    if isinstance(skin, bool) or not isinstance(skin, (int, float)) or not 0 < skin <= 1:
        raise ValueError(f"skin must be a fraction of the largest grain diameter in (0, 1], not {skin!r}")
    if neighbour_list != "verlet":
        raise ValueError(f"skin: the skin belongs to the Verlet list: add neighbour_list='verlet' (not "
                         f"{neighbour_list!r}), or leave skin out")
    return args + ["--skin", repr(float(skin))]


def run_command(exe, input_path, backend="auto", output_dir="output", t_end=None, quiet=False, vtk=False,
                max_wall=None, extra_args=(), continuing=False, overwrite=False, *, neighbour_list=None, skin=None):
    """The argument list of one ``tillsim run``: the one place it is built (``run``, ``continue_run``,
    ``run_ensemble``, ``Sweep.run_local`` and the sweep's SLURM script).  input_path: one input, or a
    list of them (an ensemble: the program runs them in one process, each with its own outputs).  continuing: carry on the series of this
    simulation in output_dir from its newest snapshot (``--continue``); overwrite: remove the
    snapshots of an earlier run of the name first (``--overwrite``).  neighbour_list, skin: the
    contact search of either backend (neighbour_list_args).  ValueError on a bad backend, t_end,
    max_wall, neighbour_list or skin, or on both continuing and overwrite."""
    if backend not in ("auto", "cpu", "cuda"):
        raise ValueError(f"backend must be 'auto', 'cpu' or 'cuda', not {backend!r}")
    if continuing and overwrite:
        raise ValueError("resume and overwrite exclude each other: carry the earlier series on, or replace it")
    inputs = [input_path] if isinstance(input_path, (str, bytes, os.PathLike)) else list(input_path)
    if not inputs:
        raise ValueError("input_path: no input")
    cmd = [os.fspath(exe), "run", *map(os.fspath, inputs), "--backend", backend, "--output-dir", os.fspath(output_dir)]
    if t_end is not None:
        # The program's rule for --t-end (a finite number >= 0); it checks the value against the
        # file: at a snapshot's own time the run is finished (nothing to do), on a fresh input it
        # must leave a step to run.
        t = float(t_end)
        if not (math.isfinite(t) and t >= 0):
            raise ValueError(f"t_end must be a finite number >= 0 (s), not {t_end!r}")
        cmd += ["--t-end", repr(t)]
    if quiet:
        cmd.append("--quiet")
    if vtk:
        cmd.append("--vtk")
    cmd += max_wall_args(max_wall)
    cmd += neighbour_list_args(neighbour_list, skin)
    if continuing:
        cmd += list(CONTINUE_ARGS)
    elif overwrite:
        cmd.append("--overwrite")
    return cmd + list(extra_args)


def run(input_path, backend="auto", tillsim=None, output_dir="output", t_end=None, quiet=False, vtk=False,
        threads=None, extra_args=(), cwd=None, max_wall=None, resume=False, overwrite=False, *, neighbour_list=None,
        skin=None):
    """Run ``tillsim run input_path``; progress lines go to sys.stderr (unless quiet).

    backend: 'auto' (GPU when usable), 'cpu' or 'cuda'.  t_end: new end time (s), for continuing
    (``--t-end``: at a snapshot's own time the run is finished and returns at once; on a fresh input
    it must leave a step to run, else RunError, exit code 2).
    threads: OpenMP threads of the CPU backend (``--threads``; default: OMP_NUM_THREADS, else one per
    core; 1 is much faster than 2 on a busy 2-core machine).
    neighbour_list: the contact search of either backend, 'cells' (the 27-cell walk every step;
    the program's default) or 'verlet' (a Verlet list rebuilt when a grain has moved half the skin:
    the same contacts, forces within round-off, the same bits on both backends), skin its skin as a
    fraction of the largest grain diameter in (0, 1] (``--neighbour-list``, ``--skin``).
    max_wall: wall-clock seconds after which the program stops with a snapshot (``--max-wall``); such
    a run returns normally, incomplete: compare the last snapshot's ``time/t`` with ``time/t_end``,
    and continue it with ``run(last_snapshot(name), ...)`` or ``run(input_path, resume=True)``.
    An earlier run's snapshots of this name in output_dir that the run would overwrite or leave in
    its series make the program refuse (RunError, exit code 2) unless resume (``--continue``: carry
    the series on from its newest snapshot; a finished one returns at once) or overwrite
    (``--overwrite``: remove them first).
    Returns the list of snapshot paths of this simulation in output_dir, oldest first.  Raises
    RunError with the program's message on a non-zero exit, FileNotFoundError when the input or the
    program is missing, ValueError on a bad backend.
    """
    input_path = os.fspath(input_path)
    cmd, rc, out, tail = _run_program([input_path], backend, tillsim, output_dir, t_end, quiet, vtk, threads,
                                      extra_args, cwd, max_wall, resume, overwrite,
                                      dict(neighbour_list=neighbour_list, skin=skin))
    if rc != 0 and not (rc == EXIT_WALL_LIMIT and max_wall is not None):
        raise RunError(cmd, rc, _message(tail, out))
    name = _name_of(input_path)
    return snapshot_paths(name, os.fspath(output_dir) if cwd is None else os.path.join(cwd, os.fspath(output_dir)))


def _run_program(inputs, backend, tillsim, output_dir, t_end, quiet, vtk, threads, extra_args, cwd, max_wall, resume,
                 overwrite, search):
    """``tillsim run INPUTS...`` with run()'s checks: (cmd, exit status, stdout, the tail of stderr)."""
    if backend not in ("auto", "cpu", "cuda"):
        raise ValueError(f"backend must be 'auto', 'cpu' or 'cuda', not {backend!r}")
    neighbour_list_args(**search)  # (bad values before the program is looked for)
    if threads is not None and backend == "cuda":
        raise ValueError("threads: the CPU backend's OpenMP threads; backend='cuda' does not run it: use "
                         "backend='cpu' or 'auto', or leave threads out")
    exe = find_tillsim(tillsim)
    base = cwd or os.getcwd()
    for p in inputs:
        if not os.path.isfile(os.path.join(base, p)):
            raise FileNotFoundError(f"input_path: {p} does not exist")
    cmd = run_command(exe, inputs, backend, output_dir, t_end, quiet, vtk, max_wall, extra_args, resume, overwrite,
                      **search)
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive integer, not {threads!r}")
        cmd += ["--threads", str(threads)]
    rc, out, tail = _stream(cmd, quiet, cwd, None)
    return cmd, rc, out, tail


EXIT_RUN_FAILED = 3  # tillsim run: the run failed (an ensemble: at least one member did)


def run_ensemble(input_paths, backend="auto", tillsim=None, output_dir="output", t_end=None, quiet=False, vtk=False,
                 threads=None, extra_args=(), cwd=None, max_wall=None, resume=False, overwrite=False, *,
                 neighbour_list=None, skin=None):
    """``tillsim run A.bin B.bin ...``: several simulations in one process, each with its own
    snapshots, status file and run log in output_dir (the options as for run(), applied to each,
    neighbour_list and skin included).
    Returns the program's exit status: 0 (every one finished), EXIT_WALL_LIMIT (some stopped at
    max_wall, none failed: call again with resume=True to carry on the unfinished ones) or
    EXIT_RUN_FAILED (some failed; the others ran on); each one's status file (read_status) says how
    it ended.  Raises RunError when the program refuses them before running any (exit code 2: a
    bad input or two of one name, named in the message) or exits otherwise."""
    inputs = [os.fspath(p) for p in input_paths]
    cmd, rc, out, tail = _run_program(inputs, backend, tillsim, output_dir, t_end, quiet, vtk, threads, extra_args,
                                      cwd, max_wall, resume, overwrite, dict(neighbour_list=neighbour_list, skin=skin))
    if rc not in (0, EXIT_WALL_LIMIT, EXIT_RUN_FAILED):
        raise RunError(cmd, rc, _message(tail, out))
    return rc


def _name_of(path):
    """The simulation name of an input or snapshot file (meta/name, else from the file name)."""
    try:
        from . import format as _fmt
        return _fmt.get_name(_fmt.read(path, verify=False, check=False))
    except Exception:  # noqa: BLE001 (a file the program refused has no trustworthy name; fall back)
        b = _SNAP_RE.sub("", os.path.basename(os.fspath(path)))
        return b[:-4] if b.endswith(".bin") else b


def snapshot_paths(name, output_dir="output"):
    """output_dir/NAME.outputNNNNN.bin, sorted by their number."""
    pat = os.path.join(glob.escape(os.fspath(output_dir)), glob.escape(name) + ".output*.bin")
    found = [p for p in glob.glob(pat) if _SNAP_RE.search(p) and _SNAP_RE.sub("", os.path.basename(p)) == name]
    return sorted(found, key=lambda p: int(_SNAP_RE.search(p).group(1)))


def last_snapshot(name, output_dir="output"):
    """The newest snapshot of simulation NAME; FileNotFoundError when there is none."""
    paths = snapshot_paths(name, output_dir)
    if not paths:
        raise FileNotFoundError(f"name: no snapshots {name}.output*.bin in {output_dir}")
    return paths[-1]


def read_status(name, output_dir="output"):
    """output_dir/NAME.status as a dict of strings: time, t_end, percent, step, last_file, state
    ("running"; "finished (t_end)" or "finished (strain rate)"; "stopped (signal)" or "stopped (wall
    limit)", incomplete: continue it; "failed: REASON") and backend (cpu or cuda: the one that ran,
    also under --backend auto; absent in files of older versions).  None when there is no file."""
    path = os.path.join(os.fspath(output_dir), name + ".status")
    try:
        with open(path) as f:
            text = f.read()
    except FileNotFoundError:
        return None
    return dict(line.split(" ", 1) for line in text.splitlines() if " " in line)


def continue_run(name, t_end, backend="auto", tillsim=None, output_dir="output", quiet=False, **kw):
    """Continue simulation NAME from its last snapshot up to the new end time t_end (s)."""
    return run(last_snapshot(name, output_dir), backend=backend, tillsim=tillsim, output_dir=output_dir,
               t_end=t_end, quiet=quiet, resume=True, **kw)


def run_simulation(sim, backend="auto", path=None, **kw):
    """Write a tillsim.builder.Simulation (input/NAME.bin, or path) and run it; returns the snapshot paths."""
    written = sim.write(path)
    return run(written, backend=backend, **kw)
