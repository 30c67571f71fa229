"""Parameter sweeps: one input file per parameter combination, run locally or as a SLURM job array.

    from tillsim.sweep import Sweep
    def make(name, dpdx, N):                 # returns a tillsim.builder.Simulation, or a sections dict
        ...
    sw = Sweep("grad", make, {"dpdx": [0, 1e3, 1e4], "N": [10e3, 20e3]})   # 6 combinations
    sw.write_inputs("input")                  # input/grad-000.bin ... grad-005.bin, input/grad.sweep.json
    sw.run_local(backend="cpu")               # one after another, each to its end
    sw.write_slurm("grad.sbatch", max_parallel=4, time="04:00:00", max_wall=4 * 3600 - 600,
                   partition="gpu", gres="gpu:1")
    # sbatch grad.sbatch  -> --array=0-5%4, one input per task, logs slurm/grad-%A_%a.out; a task
    # stopped at max_wall requeues itself and continues from its newest snapshot until it is finished
    sw.write_slurm("grad.sbatch", per_gpu=3, ...)  # -> --array=0-1: 3 inputs per task, one program (an ensemble)
    print(sw.status_table())                  # per task: parameters, state, t, last snapshot
    rows = sw.collect(fields=["walls/top/z"]) # one dict per finished task (or as_array=True)

    python -m tillsim.sweep status input      # the same table from the shell

The manifest (NAME.sweep.json) lists each task's index, input file, simulation name and parameters,
and the output folder; ``Sweep.load(manifest)`` reads it back (for status and collect).  Paths are
relative to the folder the sweep was written from.  A task whose status file says it is finished is
never run again; one stopped at the wall limit (or by a signal) continues from its newest snapshot.
"""

import argparse
import glob
import itertools
import json
import os
import sys

import numpy as np

from . import format as _fmt
from . import sweep_state as _state
from .run import EXIT_WALL_LIMIT, RunError, find_tillsim, read_status, run, run_ensemble, snapshot_paths
from .sweep_slurm import slurm_script, write_script

__all__ = ["Sweep", "combinations", "main"]

_STATUS_COLUMNS = ("state", "t", "t_end", "step", "last_file")


def combinations(grid):
    """The cartesian product of {name: [values]} as a list of {name: value}, the last name fastest."""
    if not isinstance(grid, dict) or not grid:
        raise ValueError("grid must be a non-empty dict {parameter: [values]}")
    names = list(grid)
    vals = []
    for k in names:
        v = grid[k]
        if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
            raise ValueError(f"grid[{k!r}] must be a sequence of values, not {v!r}")
        v = list(v)
        if not v:
            raise ValueError(f"grid[{k!r}] must not be empty")
        vals.append(v)
    return [dict(zip(names, combo)) for combo in itertools.product(*vals)]


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    return v


class Sweep:
    """A sweep named `name`: make(task_name, **params) builds each input."""

    def __init__(self, name, make, grid):
        from .builder import _NAME_RE
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise ValueError(f"name must be 1..200 characters from A-Z a-z 0-9 . _ -, not {name!r}")
        if not callable(make):
            raise ValueError("make must be a callable make(task_name, **params)")
        self.name, self.make = name, make
        self.tasks = combinations(grid)
        self.inputs = []
        self.input_dir = None
        self.output_dir = "output"

    def __len__(self):
        return len(self.tasks)

    def task_name(self, i):
        return f"{self.name}-{i:03d}"

    def write_inputs(self, input_dir="input"):
        """Build and write every input; returns their paths (also in the manifest NAME.sweep.json)."""
        os.makedirs(input_dir, exist_ok=True)
        self.inputs, manifest = [], []
        for i, params in enumerate(self.tasks):
            tname = self.task_name(i)
            obj = self.make(tname, **params)
            path = os.path.join(input_dir, tname + ".bin")
            if hasattr(obj, "write") and hasattr(obj, "sections"):
                if getattr(obj, "name", tname) != tname:
                    raise ValueError(f"make: the simulation for task {i} is named {obj.name!r}, expected {tname!r}")
                obj.write(path)
            elif isinstance(obj, dict):
                s = dict(obj)
                s["meta/name"] = _fmt.name_array(tname)
                _fmt.write(path, s)
            else:
                raise ValueError(f"make must return a Simulation or a sections dict, not {type(obj).__name__}")
            self.inputs.append(path)
            manifest.append(dict(index=i, name=tname, input=path, params={k: _plain(v) for k, v in params.items()}))
        self.input_dir = input_dir
        self._write_manifest(manifest)
        return list(self.inputs)

    def manifest_path(self):
        return os.path.join(self.input_dir, self.name + ".sweep.json")

    def _write_manifest(self, tasks=None):
        if tasks is None:
            tasks = [dict(index=i, name=self.task_name(i), input=p, params={k: _plain(v) for k, v in prm.items()})
                     for i, (p, prm) in enumerate(zip(self.inputs, self.tasks))]
        with open(self.manifest_path(), "w") as f:
            json.dump(dict(sweep=self.name, output_dir=os.fspath(self.output_dir), tasks=tasks), f, indent=1)

    def _use_output_dir(self, output_dir):
        if os.fspath(output_dir) != os.fspath(self.output_dir):
            self.output_dir = os.fspath(output_dir)
            self._write_manifest()

    @classmethod
    def load(cls, manifest):
        """The sweep of a manifest NAME.sweep.json written by write_inputs (no make function: for
        status, collect, run_local and write_slurm).  ValueError naming the file when it is not one."""
        try:
            with open(manifest) as f:
                m = json.load(f)
            tasks = sorted(m["tasks"], key=lambda t: t["index"])
            self = cls.__new__(cls)
            self.name, self.make = m["sweep"], None
            self.tasks = [dict(t["params"]) for t in tasks]
            self.inputs = [t["input"] for t in tasks]
            if [t["name"] for t in tasks] != [self.task_name(i) for i in range(len(tasks))]:
                raise ValueError("task names are not NAME-000, NAME-001, ...")
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{manifest}: not a sweep manifest ({type(e).__name__}: {e}); write it with "
                             "Sweep.write_inputs") from None
        self.input_dir = os.path.dirname(os.fspath(manifest))
        self.output_dir = m.get("output_dir", "output")
        return self

    def _need_inputs(self):
        if not self.inputs:
            raise ValueError("write_inputs() first")

    def run_local(self, backend="auto", tillsim=None, output_dir="output", keep_going=False, max_wall=None,
                  per_process=1, **kw):
        """Run the tasks one after another, each until it is finished: a task stopped at max_wall
        (seconds, ``--max-wall``) continues from its newest snapshot; a finished task is not run
        again; an unfinished one (stopped, or its run killed) continues from its newest snapshot.
        per_process: tasks run together in one program (an ensemble, ``tillsim run A B ...``), in
        groups of that many in task order; a group's unfinished tasks are continued together, a
        failed one drops out alone, and an input the program refuses refuses its whole group.
        kw: run()'s other options (quiet, threads, t_end, vtk, extra_args).  Returns {index: snapshot
        paths or the RunError}; stops at the first failure (after its group) unless keep_going."""
        self._need_inputs()
        if backend not in ("auto", "cpu", "cuda"):
            raise ValueError(f"backend must be 'auto', 'cpu' or 'cuda', not {backend!r}")
        if isinstance(per_process, bool) or not isinstance(per_process, int) or per_process < 1:
            raise ValueError(f"per_process must be a positive integer, not {per_process!r}")
        exe = find_tillsim(tillsim)  # before any attempt is recorded
        self._use_output_dir(output_dir)
        results = {}
        for first in range(0, len(self.inputs), per_process):
            group = list(range(first, min(first + per_process, len(self.inputs))))
            try:
                if per_process == 1:
                    results[first] = self._run_task_local(first, backend, exe, output_dir, max_wall, kw)
                    continue
                results.update(self._run_group_local(group, backend, exe, output_dir, max_wall, kw))
            except RuntimeError as e:
                results.update({i: e for i in group})
            failed = [results[i] for i in group if isinstance(results[i], RuntimeError)]
            if failed and not keep_going:
                raise failed[0]
        return results

    def _run_group_local(self, group, backend, tillsim, output_dir, max_wall, kw):
        """The tasks `group` in one program, again while some stopped at the wall limit with
        progress: {index: snapshot paths or the RunError of a failed one}."""
        done = {}
        while True:
            todo = [i for i in group if i not in done]
            for i in todo:
                name = self.task_name(i)
                if _state.is_finished(read_status(name, output_dir)):
                    done[i] = snapshot_paths(name, output_dir)
                elif not os.path.isfile(self.inputs[i]):
                    raise FileNotFoundError(f"{self.inputs[i]}: the input of task {i} does not exist; write_inputs() "
                                            "again")
            todo = [i for i in group if i not in done]
            if not todo:
                return done
            names = [self.task_name(i) for i in todo]
            before = {n: (read_status(n, output_dir) or {}).get("step") for n in names}
            resume = any(snapshot_paths(n, output_dir) for n in names) or kw.get("resume", False)
            for n in names:
                _state.record_start(n, output_dir)
            rc = 1  # the program did not run (e.g. a bad option of run)
            try:
                rc = run_ensemble([self.inputs[i] for i in todo], backend=backend, tillsim=tillsim,
                                  output_dir=output_dir, max_wall=max_wall, **dict(kw, resume=resume))
            except RunError as e:
                rc = e.returncode
                raise
            except KeyboardInterrupt:
                rc = 130  # the program was stopped with a snapshot (SIGTERM from run)
                raise
            finally:
                for n in names:
                    status = read_status(n, output_dir) or {}
                    _state.record_exit(n, output_dir, _member_exit(status, rc), status.get("step"))
            progress = False
            for i, n in zip(todo, names):
                status = read_status(n, output_dir) or {}
                state = _state.task_state(status, None)[0]
                if state == "stopped (wall limit)":
                    progress = progress or status.get("step") != before[n]
                elif state == "failed":
                    done[i] = RunError([n], 3, f"{n}: {status.get('state', 'failed')}")
                else:
                    done[i] = snapshot_paths(n, output_dir)
            if not progress and any(i not in done for i in group):
                stuck = [n for i, n in zip(todo, names) if i not in done]
                raise RunError(stuck, EXIT_WALL_LIMIT, f"{', '.join(stuck)}: no progress before the wall-clock limit; "
                               "raise max_wall")

    def _run_task_local(self, i, backend, tillsim, output_dir, max_wall, kw):
        name = self.task_name(i)
        while True:
            status = read_status(name, output_dir)
            if _state.is_finished(status):
                return snapshot_paths(name, output_dir)
            snaps = snapshot_paths(name, output_dir)
            start = snaps[-1] if snaps else self.inputs[i]
            if not os.path.isfile(start):
                raise FileNotFoundError(f"{start}: the input of task {i} does not exist; write_inputs() again")
            step_before = (status or {}).get("step")
            _state.record_start(name, output_dir)
            rc = 0
            try:
                run(start, backend=backend, tillsim=tillsim, output_dir=output_dir, max_wall=max_wall,
                    **dict(kw, resume=bool(snaps) or kw.get("resume", False)))
            except RunError as e:
                rc = e.returncode
                raise
            except KeyboardInterrupt:
                rc = 130  # the program was stopped with a snapshot (SIGTERM from run)
                raise
            except Exception:
                rc = 1  # the program did not run (e.g. a bad option of run)
                raise
            finally:
                _state.record_exit(name, output_dir, rc, (read_status(name, output_dir) or {}).get("step"))
            status = read_status(name, output_dir) or {}
            if _state.task_state(status, None)[0] != "stopped (wall limit)":
                return snapshot_paths(name, output_dir)
            if status.get("step") == step_before:
                raise RunError([name], EXIT_WALL_LIMIT, f"{name}: no progress before the wall-clock limit (step "
                               f"{step_before}); raise max_wall")

    def write_slurm(self, path, max_parallel=None, tillsim=None, backend="auto", output_dir="output",
                    log_dir="slurm", time=None, partition=None, gres=None, cpus_per_task=None, mem=None,
                    account=None, extra_sbatch=(), setup=(), resume=True, max_wall=None, retries=0, per_gpu=1):
        """A SLURM job-array script: task $SLURM_ARRAY_TASK_ID runs input number ID, until it is
        finished; logs LOG_DIR/NAME-%A_%a.out (%A: the array job id, %a: the task; appended to by
        each continuation).  max_parallel adds %M (at most M tasks at a time).  setup: shell lines
        run before (module load ..., cd ...).  Paths are relative to the folder sbatch is called
        from (log_dir is created here, as SLURM needs it before the job starts).
        tillsim: the program as the script calls it; default: this machine's (find_tillsim), as an
        absolute path (pass "tillsim" to take the one on the compute node's PATH).
        max_wall: seconds after which a task stops with a snapshot (``--max-wall``), a few minutes
        below ``time``; the task then requeues itself (``scontrol requeue``) and continues from that
        snapshot, so SLURM records no failure.  retries: requeues of a failed run (exit 3) per
        submission; bad input (exit 2) is never retried.
        resume (default): a task whose simulation is finished returns at once, one with snapshots
        continues from the newest (submitting the script again carries on what is unfinished);
        resume=False starts every task from its input (continuations still continue).
        per_gpu: inputs per array task, run in one program (an ensemble, ``tillsim run A B ...``;
        task T runs inputs T*K to T*K+K-1, so ceil(n/K) tasks, each given the resources of one,
        e.g. gres="gpu:1"): the task leaves out its finished members, continues the unfinished
        ones together after a wall-limit stop and retries each failed one on its own (retries per
        member); the task ends COMPLETED when all of them are finished, FAILED (exit 3) when one is
        out of retries (after the others are finished) and at once on bad input (exit 2: the
        program refuses the whole slice).
        Returns path."""
        self._need_inputs()
        n = len(self.inputs)
        if max_parallel is not None and (isinstance(max_parallel, bool) or not isinstance(max_parallel, int)
                                         or max_parallel < 1):
            raise ValueError(f"max_parallel must be a positive integer, not {max_parallel!r}")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ValueError(f"retries must be an integer >= 0, not {retries!r}")
        if isinstance(per_gpu, bool) or not isinstance(per_gpu, int) or per_gpu < 1:
            raise ValueError(f"per_gpu must be a positive integer, not {per_gpu!r}")
        exe = os.path.abspath(find_tillsim()) if tillsim is None else os.fspath(tillsim)
        self._use_output_dir(output_dir)
        sbatch = (("time", time), ("partition", partition), ("gres", gres), ("cpus-per-task", cpus_per_task),
                  ("mem", mem), ("account", account))
        text = slurm_script(self.name, self.inputs, [self.task_name(i) for i in range(n)], self.manifest_path(), exe,
                            backend, os.fspath(output_dir), os.fspath(log_dir), max_parallel, sbatch, extra_sbatch,
                            setup, bool(cpus_per_task), resume, max_wall, retries, per_gpu)
        return write_script(path, text, log_dir)

    def status(self, output_dir=None):
        """One dict per task: index, name, the parameters, state (one of tillsim.sweep_state.STATES:
        not started, running, stopped (wall limit), stopped (signal), finished, failed), detail (the
        reason, e.g. t_end or exit 2), t and t_end (s), step, last_file (the newest snapshot) and
        attempts (runs of the program so far).  output_dir: default the one last used."""
        self._need_inputs()
        out = os.fspath(self.output_dir if output_dir is None else output_dir)
        rows = []
        for i, params in enumerate(self.tasks):
            name = self.task_name(i)
            status, attempts = read_status(name, out), _state.read_attempts(name, out)
            state, detail = _state.task_state(status, attempts)
            snaps = snapshot_paths(name, out)
            st = status or {}
            row = dict(index=i, name=name, **params, state=state, detail=detail, t=_num(st.get("time")),
                       t_end=_num(st.get("t_end")), step=_num(st.get("step"), int),
                       last_file=snaps[-1] if snaps else st.get("last_file", ""),
                       attempts=sum(1 for a in attempts if a.get("start")))
            rows.append(row)
        return rows

    def status_table(self, output_dir=None):
        """status() as a text table, one line per task."""
        rows = self.status(output_dir)
        cols = ["index", "name"] + list(self.tasks[0]) + list(_STATUS_COLUMNS)
        counts = {s: sum(r["state"] == s for r in rows) for s in _state.STATES}
        summary = ", ".join(f"{k} {v}" for k, v in counts.items() if v)
        return _state.format_table(rows, cols) + f"\n{self.name}: {len(rows)} tasks: {summary}"

    def collect(self, fields=(), fn=None, output_dir=None, as_array=False):
        """One row per finished task: index, name, the parameters, t (s) and step of its last
        snapshot, file (that snapshot), each of fields (section names of scalars, e.g.
        "walls/top/z": their value; other sections: the array), and what fn(sections, row) returns
        (a dict of further columns; sections: the snapshot as tillsim.format.read gives it).  Tasks
        not finished are left out (status() lists them).  as_array: a numpy structured array (scalar
        columns only) instead of a list of dicts."""
        rows = []
        for r in self.status(output_dir):
            if r["state"] != "finished":
                continue
            snap = r["last_file"]
            sec = _fmt.read(snap)
            row = {k: r[k] for k in ["index", "name"] + list(self.tasks[r["index"]])}
            row.update(t=float(sec["time/t"]), step=int(sec["time/step"]), file=snap)
            for f in fields:
                if f not in sec:
                    raise ValueError(f"collect: fields: {f!r} is not a section of {snap} (see docs/format.md)")
                v = np.asarray(sec[f])
                row[f] = v.item() if v.size == 1 else v
            if fn is not None:
                extra = fn(sec, dict(row))
                if not isinstance(extra, dict):
                    raise ValueError(f"collect: fn must return a dict of columns, not {type(extra).__name__}")
                row.update(extra)
            rows.append(row)
        return _structured(rows) if as_array else rows


def _member_exit(status, rc):
    """The exit status a member of an ensemble would have had alone, from its status file after the
    program's exit status rc (the worst of its members')."""
    raw = status.get("state", "")
    if rc in (0, 75, 3) and raw:
        if _state.is_finished(status):
            return 0
        if _state.task_state(status, None)[0] == "stopped (wall limit)":
            return EXIT_WALL_LIMIT
        if raw.startswith("failed"):
            return 3
    return rc


def _num(text, kind=float):
    try:
        return kind(text)
    except (TypeError, ValueError):
        return None


def _structured(rows):
    """A list of dicts with the same keys as a numpy structured array (one field per key)."""
    if not rows:
        return np.zeros(0, dtype=[("index", "i8"), ("name", "U1")])
    keys = list(rows[0])
    cols = []
    for k in keys:
        col = np.asarray([r[k] for r in rows])
        if col.ndim != 1:
            raise ValueError(f"collect: column {k!r} is not a scalar; as_array takes scalar columns only")
        cols.append(col)
    out = np.zeros(len(rows), dtype=[(k, c.dtype) for k, c in zip(keys, cols)])
    for k, c in zip(keys, cols):
        out[k] = c
    return out


def _manifests(path):
    if os.path.isdir(path):
        found = sorted(glob.glob(os.path.join(glob.escape(path), "*.sweep.json")))
        if not found:
            raise ValueError(f"{path}: no sweep manifest (NAME.sweep.json) in this folder; give the input folder "
                             "of the sweep or its manifest")
        return found
    return [path]


def main(argv=None):
    """``python -m tillsim.sweep status PATH [--output-dir DIR]``: the status table of each sweep
    whose manifest is PATH or in the folder PATH (run from the folder the sweep was written from).
    Exit status 0, or 2 with a one-line message when PATH holds no sweep."""
    ap = argparse.ArgumentParser(prog="python -m tillsim.sweep", description="state of the tasks of a sweep")
    sub = ap.add_subparsers(dest="command", required=True)
    st = sub.add_parser("status", help="per task: parameters, state, t, last snapshot")
    st.add_argument("path", help="the sweep's manifest (input/NAME.sweep.json) or its input folder")
    st.add_argument("--output-dir", help="where the snapshots are (default: the manifest's)")
    args = ap.parse_args(argv)
    try:
        sweeps = [Sweep.load(m) for m in _manifests(args.path)]
    except ValueError as e:
        print(f"tillsim.sweep: {e}", file=sys.stderr)
        return 2
    print("\n\n".join(sw.status_table(args.output_dir) for sw in sweeps))
    return 0


if __name__ == "__main__":
    sys.exit(main())
