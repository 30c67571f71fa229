"""Parameter sweeps: one input file per parameter combination, run locally or as a SLURM job array.

    from tillsim.sweep import Sweep
    def make(name, dpdx, N):                 # returns a tillsim.builder.Simulation, or a sections dict
        ...
    sw = Sweep("grad", make, {"dpdx": [0, 1e3, 1e4], "N": [10e3, 20e3]})   # 6 combinations
    sw.write_inputs("input")                  # input/grad-000.bin ... grad-005.bin, input/grad.sweep.json
    sw.run_local(backend="cpu")               # one after another
    sw.write_slurm("grad.sbatch", max_parallel=4, time="04:00:00", partition="gpu", gres="gpu:1")
    # sbatch grad.sbatch  -> --array=0-5%4, one input per task, logs slurm/grad-%A_%a.out
    # (sbatch it again: unfinished tasks continue from their newest snapshots, `tillsim run --continue`)

The manifest (NAME.sweep.json) lists each task's index, input file, simulation name and parameters.
"""

import itertools
import json
import os
import shlex

import numpy as np

from . import format as _fmt
from .run import max_wall_args, run

__all__ = ["Sweep", "combinations"]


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
        with open(os.path.join(input_dir, self.name + ".sweep.json"), "w") as f:
            json.dump(dict(sweep=self.name, tasks=manifest), f, indent=1)
        return list(self.inputs)

    def _need_inputs(self):
        if not self.inputs:
            raise ValueError("write_inputs() first")

    def run_local(self, backend="auto", tillsim=None, output_dir="output", keep_going=False, **kw):
        """Run the inputs one after another.  Returns {index: snapshot paths or the RunError}; stops at
        the first failure unless keep_going.  kw goes to tillsim.run.run: a sweep run again into the
        same output_dir needs resume=True (carry each task on; finished ones return at once) or
        overwrite=True (start each again), else the program refuses the earlier snapshots."""
        self._need_inputs()
        results = {}
        for i, path in enumerate(self.inputs):
            try:
                results[i] = run(path, backend=backend, tillsim=tillsim, output_dir=output_dir, **kw)
            except RuntimeError as e:
                results[i] = e
                if not keep_going:
                    raise
        return results

    def write_slurm(self, path, max_parallel=None, tillsim="tillsim", backend="auto", output_dir="output",
                    log_dir="slurm", time=None, partition=None, gres=None, cpus_per_task=None, mem=None,
                    account=None, extra_sbatch=(), setup=(), resume=True, max_wall=None):
        """A SLURM job-array script: task $SLURM_ARRAY_TASK_ID runs input number ID; logs
        LOG_DIR/NAME-%A_%a.out (%A: the array job id, %a: the task).  max_parallel adds %M (at most M
        tasks at a time).  setup: shell lines run before (module load ..., cd ...).  Paths are relative
        to the folder sbatch is called from (log_dir is created here, as SLURM needs it before the
        job starts).
        resume (default): each task runs with ``tillsim run --continue``: one whose simulation already
        has snapshots in output_dir carries them on from the newest, so submitting the script again
        carries unfinished runs on past a job's time limit (a finished task says so and exits 0).
        Without it a task refuses the snapshots of an earlier submission (exit code 2).  max_wall:
        seconds after which each task stops with a snapshot (``tillsim run --max-wall``; exit status
        75), e.g. a few minutes below ``time``.
        Returns path."""
        self._need_inputs()
        n = len(self.inputs)
        if max_parallel is not None and (isinstance(max_parallel, bool) or not isinstance(max_parallel, int)
                                         or max_parallel < 1):
            raise ValueError(f"max_parallel must be a positive integer, not {max_parallel!r}")
        if backend not in ("auto", "cpu", "cuda"):
            raise ValueError(f"backend must be 'auto', 'cpu' or 'cuda', not {backend!r}")
        wall = "".join(" " + a for a in max_wall_args(max_wall))
        array = f"0-{n - 1}" + (f"%{max_parallel}" if max_parallel else "")
        lines = ["#!/bin/bash", f"#SBATCH --job-name={self.name}", f"#SBATCH --array={array}",
                 f"#SBATCH --output={log_dir}/{self.name}-%A_%a.out",
                 f"#SBATCH --error={log_dir}/{self.name}-%A_%a.err"]
        for key, val in (("time", time), ("partition", partition), ("gres", gres), ("cpus-per-task", cpus_per_task),
                         ("mem", mem), ("account", account)):
            if val is not None:
                lines.append(f"#SBATCH --{key}={val}")
        lines += [f"#SBATCH {e}" for e in extra_sbatch]
        lines += ["# written by tillsim.sweep: one input per array task (manifest: "
                  f"{os.path.join(self.input_dir, self.name + '.sweep.json')})", "set -euo pipefail",
                  f"mkdir -p {shlex.quote(log_dir)} {shlex.quote(output_dir)}"]
        lines += list(setup)
        if cpus_per_task:
            lines.append('export OMP_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"')
        lines.append("inputs=(")
        lines += [f"  {shlex.quote(p)}" for p in self.inputs]
        lines.append(")")
        lines.append('input="${inputs[$SLURM_ARRAY_TASK_ID]}"')
        lines += ['echo "tillsim sweep task $SLURM_ARRAY_TASK_ID: $input"',
                  f'exec {shlex.quote(tillsim)} run "$input" --backend {backend} --output-dir {shlex.quote(output_dir)}'
                  + wall + (" --continue" if resume else "")]
        d = os.path.dirname(os.fspath(path))
        if d:
            os.makedirs(d, exist_ok=True)
        with open(path, "w") as f:
            f.write("\n".join(lines) + "\n")
        os.chmod(path, 0o755)
        os.makedirs(log_dir, exist_ok=True)  # SLURM opens the log files before the script runs
        return path
