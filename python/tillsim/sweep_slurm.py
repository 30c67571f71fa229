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

With K inputs per array task (``per_task``, ``Sweep.write_slurm(per_gpu=K)``) a task runs its slice
of K inputs in one program (an ensemble, ``tillsim run A B ...``): the members whose status files
say they are finished are left out, the others run together (with ``--continue`` once any has
snapshots: each carries on from its own newest).  Each member's attempts file records its own end
(from its status file: 0 finished, 75 stopped at the wall limit, 3 failed).  The task requeues
itself while a member stopped at the wall limit and any member progressed, or while a failed
member has retries left (RETRIES per member and submission); a member out of retries is left out
of the later attempts, and the task ends FAILED (exit 3) once the others are finished.  An input
the program refuses (exit 2) refuses the whole slice, at once.
"""

import os
import shlex

from .run import run_command

__all__ = ["slurm_script"]

# stand for the shell's "$input" (one input) and "${todo_inputs[@]}" (a slice's unfinished inputs)
# in the command line built by run_command
_INPUT = "\0input\0"
_INPUTS = "\0inputs\0"
_WORDS = {_INPUT: '"$input"', _INPUTS: '"${todo_inputs[@]}"'}


def _shell_command(argv):
    """argv as shell words, the input placeholders as the shell's arrays."""
    return " ".join(_WORDS.get(a) or shlex.quote(a) for a in argv)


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


# K inputs per array task, run as one ensemble (see the module docstring).
_ENSEMBLE_BODY = r'''
task=$SLURM_ARRAY_TASK_ID
job="${SLURM_ARRAY_JOB_ID:-$SLURM_JOB_ID}_$task"
first=$((task * per_task))
slice_names=("${names[@]:first:per_task}")
slice_inputs=("${inputs[@]:first:per_task}")
say() { echo "tillsim sweep task $task (${slice_names[*]}): $*"; }
status_field() { sed -n "s/^$2 //p" "$output_dir/$1.status" 2>/dev/null | head -n 1 || true; }  # NAME FIELD
failures() {  # NAME: the member's failed runs (exit 3) in this job
  local n
  n=$(grep -c "^exit=3 .* job=$job\$" "$output_dir/$1.attempts" 2>/dev/null) || true
  echo "${n:-0}"
}
member_exit() {  # NAME RC: the member's own end after the program's exit RC (the worst member's)
  local state
  state=$(status_field "$1" state)
  if [ -n "$state" ] && { [ "$2" = 0 ] || [ "$2" = 75 ] || [ "$2" = 3 ]; }; then
    case "$state" in
      "stopped (wall limit)" | "finished (wall limit)") echo 75; return ;;
      "stopped (signal)" | "finished (signal)") ;;
      finished*) echo 0; return ;;
      failed*) echo 3; return ;;
    esac
  fi
  echo "$2"
}

# The slice's members still to run: not finished, and with retries left after failures in this job.
todo_names=()
todo_inputs=()
gave_up=()
continuing=0
for k in "${!slice_names[@]}"; do
  name=${slice_names[$k]}
  if [ "$resume" = 1 ] || [ "${SLURM_RESTART_COUNT:-0}" -gt 0 ]; then
    case "$(status_field "$name" state)" in
      "finished (wall limit)" | "finished (signal)") ;;  # stopped (older versions' words): continue
      finished*) say "$name already $(status_field "$name" state) at t = $(status_field "$name" time) s"; continue ;;
    esac
    if [ "$(failures "$name")" -gt "$retries" ]; then
      gave_up+=("$name")
      continue
    fi
    if ls "$output_dir/$name".output*.bin >/dev/null 2>&1; then continuing=1; fi
  fi
  todo_names+=("$name")
  todo_inputs+=("${slice_inputs[$k]}")
done
if [ ${#todo_names[@]} -eq 0 ]; then
  if [ ${#gave_up[@]} -gt 0 ]; then
    say "failed: ${gave_up[*]} (out of retries)" >&2
    exit 3
  fi
  exit 0
fi

declare -A step_before
for name in "${todo_names[@]}"; do
  step_before[$name]=$(status_field "$name" step)
  echo "start job=$job" >>"$output_dir/$name.attempts"
done
if [ "$continuing" = 1 ]; then
  cmd=(@CONTINUE@)
else
  cmd=(@START@)
fi
say "${cmd[*]}"
rc=0
"${cmd[@]}" || rc=$?

progress=0 stopped=0 retry=0
for name in "${todo_names[@]}"; do
  step_after=$(status_field "$name" step)
  own=$(member_exit "$name" "$rc")
  echo "exit=$own step=${step_after:-0} job=$job" >>"$output_dir/$name.attempts"
  case $own in
    75)
      stopped=1
      if [ "$step_after" != "${step_before[$name]}" ]; then progress=1; fi ;;
    3)
      if [ "$(failures "$name")" -le "$retries" ]; then retry=1; else gave_up+=("$name"); fi ;;
  esac
done

requeue() {  # requeue this array task; false (with the reason on stderr) when SLURM refuses
  scontrol requeue "$job"
}
case $rc in
  0 | 75 | 3) ;;
  *) exit "$rc" ;;  # 2: refused before running, never retried; 1: a bug; 128 + N: a signal
esac
if [ "$stopped" = 1 ] && [ "$progress" = 0 ] && [ "$retry" = 0 ]; then
  say "no progress before the wall-clock limit; not continued: raise max_wall" >&2
  exit 3
fi
if [ "$stopped" = 1 ] || [ "$retry" = 1 ]; then
  if requeue; then
    say "requeued to continue (stopped at the wall-clock limit: $stopped, a failed member retried: $retry; SLURM notes: CANCELLED DUE TO JOB REQUEUE)"
    exit 0
  fi
  say "scontrol requeue failed: submit this script again to continue" >&2
  exit 75
fi
if [ ${#gave_up[@]} -gt 0 ]; then
  say "failed: ${gave_up[*]}" >&2
  exit 3
fi
say "finished"
exit 0
'''


def slurm_script(name, inputs, names, manifest, tillsim, backend="auto", output_dir="output", log_dir="slurm",
                 max_parallel=None, sbatch=(), extra_sbatch=(), setup=(), threads_from_slurm=False, resume=True,
                 max_wall=None, retries=0, per_task=1):
    """The script's text (see the module docstring).  sbatch: (option, value) pairs for #SBATCH lines
    (value None: left out); tillsim: the program as written into the script; per_task: inputs per
    array task (more than one: run as an ensemble)."""
    n_tasks = -(-len(inputs) // per_task)
    lines = _header(name, n_tasks, max_parallel, log_dir, sbatch)
    lines += [f"#SBATCH {e}" for e in extra_sbatch]
    each = "one input per array task" if per_task == 1 else f"{per_task} inputs per array task, run in one program"
    lines += [f"# written by tillsim.sweep: {each} (manifest: {manifest}).",
              "# A task stopped at --max-wall requeues itself and continues from its newest snapshot; a",
              "# finished task returns at once; bad input (exit 2) or a failed run (exit 3) ends FAILED.",
              "set -euo pipefail",
              ': "${SLURM_ARRAY_TASK_ID:?this is a SLURM job-array script: submit it with sbatch}"',
              f"mkdir -p {shlex.quote(log_dir)} {shlex.quote(output_dir)}"]
    lines += list(setup)
    if threads_from_slurm:
        lines.append('export OMP_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"')
    lines += [f"output_dir={shlex.quote(output_dir)}", f"resume={1 if resume else 0}",
              f"retries={int(retries)}  # requeues of a failed run (exit 3) per submission" +
              (" and member" if per_task > 1 else "")]
    if per_task > 1:
        lines.append(f"per_task={int(per_task)}  # inputs per array task: task T runs inputs T*{per_task} ...")
    lines += ["inputs=("] + [f"  {shlex.quote(p)}" for p in inputs] + [")"]
    lines += ["names=("] + [f"  {shlex.quote(t)}" for t in names] + [")"]
    placeholder, body = (_INPUT, _BODY) if per_task == 1 else ([_INPUTS], _ENSEMBLE_BODY)

    def command(continuing):
        return _shell_command(run_command(tillsim, placeholder, backend, output_dir, max_wall=max_wall,
                                          continuing=continuing))
    body = body.replace("@START@", command(False)).replace("@CONTINUE@", command(True))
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
