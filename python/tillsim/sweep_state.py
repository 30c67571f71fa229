"""The state of one sweep task, from its status file and its attempts file.

The program writes OUTPUT/NAME.status (see ``tillsim.run.read_status``).  The sweep (its SLURM
script and ``Sweep.run_local``) adds OUTPUT/NAME.attempts, one line when an attempt starts and one
when it ends:

    start job=JOB
    exit=RC step=STEP job=JOB

JOB is ``ARRAYJOB_TASK`` under SLURM and ``local`` for ``run_local``; RC is the program's exit
status (0: finished, 75: stopped at --max-wall, 2: bad input, 3: the run failed); STEP is the
status file's step after the attempt.  The attempts file names failures the status file cannot
(an input the program refused has no status file) and bounds the retries of a failed task.
"""

import os

__all__ = ["STATES", "attempts_path", "read_attempts", "record_start", "record_exit", "task_state", "is_finished",
           "format_table"]

STATES = ("not started", "running", "stopped (wall limit)", "stopped (signal)", "finished", "failed")

# status-file states after which the simulation is not complete and continues from its newest snapshot
# (the program writes "stopped (...)"; status files of older versions say "finished (...)")
_STOPS = {"stopped (wall limit)": "stopped (wall limit)", "stopped (signal)": "stopped (signal)",
          "finished (wall limit)": "stopped (wall limit)", "finished (signal)": "stopped (signal)"}


def attempts_path(name, output_dir):
    return os.path.join(os.fspath(output_dir), name + ".attempts")


def read_attempts(name, output_dir):
    """The attempts file as a list of dicts: {"start": True, "job": ...} or {"exit": int, "step": str,
    "job": ...}; [] when there is none.  Lines it cannot parse are skipped."""
    try:
        with open(attempts_path(name, output_dir)) as f:
            lines = f.read().splitlines()
    except FileNotFoundError:
        return []
    out = []
    for line in lines:
        words = line.split()
        if not words:
            continue
        fields = dict(w.split("=", 1) for w in words if "=" in w)
        if words[0] == "start":
            out.append({"start": True, "job": fields.get("job", "")})
        elif "exit" in fields:
            try:
                out.append({"exit": int(fields["exit"]), "step": fields.get("step", ""), "job": fields.get("job", "")})
            except ValueError:
                continue
    return out


def _append(name, output_dir, line):
    os.makedirs(os.fspath(output_dir), exist_ok=True)
    with open(attempts_path(name, output_dir), "a") as f:
        f.write(line + "\n")


def record_start(name, output_dir, job="local"):
    _append(name, output_dir, f"start job={job}")


def record_exit(name, output_dir, rc, step, job="local"):
    _append(name, output_dir, f"exit={int(rc)} step={step or 0} job={job}")


def is_finished(status):
    """True when the status file says the simulation is complete (finished, but not stopped at the
    wall limit or by a signal): such a task is never run again."""
    raw = (status or {}).get("state", "")
    return raw.startswith("finished") and raw not in _STOPS


def task_state(status, attempts):
    """(state, detail): state is one of STATES; detail the status file's reason or the exit status."""
    raw = (status or {}).get("state", "")
    if attempts and attempts[-1].get("start"):
        return "running", raw  # an attempt began and has not ended (or its job died)
    if raw in _STOPS:
        return _STOPS[raw], raw
    if is_finished(status):
        return "finished", raw[len("finished"):].strip(" ()")
    if raw.startswith("failed"):
        return "failed", raw[len("failed"):].strip(" ():")
    last = attempts[-1] if attempts else None
    if last is not None and last["exit"] not in (0, 75):
        return "failed", f"exit {last['exit']}"
    if status is None:
        return "not started", ""
    return "running", raw


def format_table(rows, columns):
    """rows (dicts) as a text table with the given columns, one line per row."""
    def cell(v):
        if isinstance(v, float):
            return f"{v:.6g}"
        return "" if v is None else str(v)
    cells = [[cell(r.get(c)) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[k]) for row in cells]) for k, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths)).rstrip()]
    lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip() for row in cells]
    return "\n".join(lines)
