"""The SLURM job-array script of a sweep (``Sweep.write_slurm``): one input per array task, which
finishes itself.

A task whose status file says the simulation is finished returns at once (exit 0).  Otherwise it
runs the program on its input, or on its newest snapshot when it has one.  When the program stops
at --max-wall (exit 75) and made progress, the task requeues itself (``scontrol requeue
ARRAYJOB_TASK``: the same array task, the same log files, opened for appending, under the array's
%M limit) and exits 0, so SLURM records the stop as REQUEUED and the last attempt as COMPLETED.  A
failed run (exit 3) is requeued at most RETRIES times per submission; bad input (exit 2) never is:
those end FAILED.  A stop by a signal (scancel, SLURM's own time limit) is not continued: submit the
script again for that.
"""

import os
import shlex

from .run import run_command

__all__ = ["slurm_script"]

_INPUT = "\0input\0"  # stands for the shell's "$input" in the command line built by run_command


def _shell_command(argv):
    """argv as shell words, the input placeholder as "$input"."""
    return " ".join('"$input"' if a == _INPUT else shlex.quote(a) for a in argv)


def _header(name, n, max_parallel, log_dir, sbatch):
    array = f"0-{n - 1}" + (f"%{max_parallel}" if max_parallel else "")
    lines = ["#!/bin/bash", f"#SBATCH --job-name={name}", f"#SBATCH --array={array}",
             f"#SBATCH --output={log_dir}/{name}-%A_%a.out", f"#SBATCH --error={log_dir}/{name}-%A_%a.err",
             "#SBATCH --open-mode=append", "#SBATCH --requeue"]
    lines += [f"#SBATCH --{key}={val}" for key, val in sbatch if val is not None]
    return lines


_BODY = r'''
task=$SLURM_ARRAY_TASK_ID
name=${names[$task]}
job="${SLURM_ARRAY_JOB_ID:-$SLURM_JOB_ID}_$task"
status_file="$output_dir/$name.status"
attempts_file="$output_dir/$name.attempts"
say() { echo "tillsim sweep task $task ($name): $*"; }
status_field() { sed -n "s/^$1 //p" "$status_file" 2>/dev/null | head -n 1 || true; }

input="${inputs[$task]}"
last=""
if [ "$resume" = 1 ] || [ "${SLURM_RESTART_COUNT:-0}" -gt 0 ]; then
  case "$(status_field state)" in
    "finished (wall limit)" | "finished (signal)") ;;  # stopped (older versions' words): continue
    finished*) say "already $(status_field state) at t = $(status_field time) s"; exit 0 ;;
  esac
  last=$(ls -1 "$output_dir/$name".output*.bin 2>/dev/null | sort -V | tail -n 1 || true)
fi
step_before=$(status_field step)
if [ -n "$last" ]; then
  input=$last
  cmd=(@CONTINUE@)
else
  cmd=(@START@)
fi
say "${cmd[*]}"
echo "start job=$job" >>"$attempts_file"
rc=0
"${cmd[@]}" || rc=$?
step_after=$(status_field step)
echo "exit=$rc step=${step_after:-0} job=$job" >>"$attempts_file"

requeue() {  # requeue this array task; false (with the reason on stderr) when SLURM refuses
  scontrol requeue "$job"
}
case $rc in
  0) say "finished"; exit 0 ;;
  75)
    if [ "$step_after" = "$step_before" ]; then
      say "no progress before the wall-clock limit (step ${step_after:-0}); not continued: raise max_wall" >&2
      exit 3
    fi
    if requeue; then
      say "stopped at the wall-clock limit at step $step_after; requeued to continue (SLURM notes: CANCELLED DUE TO JOB REQUEUE)"
      exit 0
    fi
    say "stopped at the wall-clock limit, but scontrol requeue failed: submit this script again to continue" >&2
    exit 75 ;;
  3)
    failures=$(grep -c "^exit=3 .* job=$job\$" "$attempts_file" || true)
    if [ "$failures" -le "$retries" ] && requeue; then
      say "the run failed (exit 3); requeued (retry $failures of $retries)"
      exit 0
    fi
    exit 3 ;;
  *) exit "$rc" ;;
esac
'''


def slurm_script(name, inputs, names, manifest, tillsim, backend="auto", output_dir="output", log_dir="slurm",
                 max_parallel=None, sbatch=(), extra_sbatch=(), setup=(), threads_from_slurm=False, resume=True,
                 max_wall=None, retries=0):
    """The script's text (see the module docstring).  sbatch: (option, value) pairs for #SBATCH lines
    (value None: left out); tillsim: the program as written into the script."""
    lines = _header(name, len(inputs), max_parallel, log_dir, sbatch)
    lines += [f"#SBATCH {e}" for e in extra_sbatch]
    lines += [f"# written by tillsim.sweep: one input per array task (manifest: {manifest}).",
              "# A task stopped at --max-wall requeues itself and continues from its newest snapshot; a",
              "# finished task returns at once; bad input (exit 2) or a failed run (exit 3) ends FAILED.",
              "set -euo pipefail",
              ': "${SLURM_ARRAY_TASK_ID:?this is a SLURM job-array script: submit it with sbatch}"',
              f"mkdir -p {shlex.quote(log_dir)} {shlex.quote(output_dir)}"]
    lines += list(setup)
    if threads_from_slurm:
        lines.append('export OMP_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"')
    lines += [f"output_dir={shlex.quote(output_dir)}", f"resume={1 if resume else 0}",
              f"retries={int(retries)}  # requeues of a failed run (exit 3) per submission"]
    lines += ["inputs=("] + [f"  {shlex.quote(p)}" for p in inputs] + [")"]
    lines += ["names=("] + [f"  {shlex.quote(t)}" for t in names] + [")"]

    def command(continuing):
        return _shell_command(run_command(tillsim, _INPUT, backend, output_dir, max_wall=max_wall,
                                          continuing=continuing))
    body = _BODY.replace("@START@", command(False)).replace("@CONTINUE@", command(True))
    return "\n".join(lines) + body


def write_script(path, text, log_dir):
    d = os.path.dirname(os.fspath(path))
    if d:
        os.makedirs(d, exist_ok=True)
    with open(path, "w") as f:
        f.write(text)
    os.chmod(path, 0o755)
    os.makedirs(log_dir, exist_ok=True)  # SLURM opens the log files before the script runs
    return path
