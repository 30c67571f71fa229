"""tillsim.sweep: one input per combination, local runs, SLURM job-array scripts."""
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation
from tillsim.run import RunError
from tillsim.sweep import Sweep, combinations

PYDIR = str(pathlib.Path(__file__).resolve().parents[1])


def make(name, mu, N):
    sim = Simulation(name)
    sim.set_domain(length=(0.1, 0.1, 0.1))
    sim.add_random_grains(4, radius_mean=0.01, seed=3)
    sim.set_material(mu=mu)
    sim.set_top_wall("stress", sigma0=N, mass=1.0)
    sim.set_time(t_end=0.002, file_dt=0.001)
    return sim


def test_combinations():
    c = combinations({"a": [1, 2], "b": ["x", "y", "z"]})
    assert len(c) == 6 and c[0] == {"a": 1, "b": "x"} and c[1] == {"a": 1, "b": "y"} and c[-1] == {"a": 2, "b": "z"}
    for bad in ({}, {"a": []}, {"a": 3}, {"a": "abc"}):
        with pytest.raises(ValueError, match="^grid"):
            combinations(bad)


def test_inputs_manifest_and_slurm_script(tmp_path):
    os.chdir(tmp_path)
    sw = Sweep("sw", make, {"mu": [0.3, 0.5, 0.7], "N": [1e4, 2e4]})
    paths = sw.write_inputs("input")
    assert len(sw) == 6 and paths == [os.path.join("input", f"sw-{i:03d}.bin") for i in range(6)]
    s = tf.read(paths[4])  # mu = 0.7, N = 1e4
    assert tf.get_name(s) == "sw-004" and float(s["material/mu"]) == 0.7 and float(s["walls/top/sigma0"]) == 1e4
    man = json.load(open("input/sw.sweep.json"))
    assert man["tasks"][4] == {"index": 4, "name": "sw-004", "input": paths[4], "params": {"mu": 0.7, "N": 1e4}}
    script = sw.write_slurm("sw.sbatch", max_parallel=2, tillsim="/opt/tillsim/bin/tillsim", backend="cuda",
                            time="02:00:00", partition="gpu", gres="gpu:1", cpus_per_task=4,
                            setup=["echo setting up"])
    text = open(script).read()
    assert text.startswith("#!/bin/bash\n")
    for line in ["#SBATCH --array=0-5%2", "#SBATCH --job-name=sw", "#SBATCH --output=slurm/sw-%A_%a.out",
                 "#SBATCH --error=slurm/sw-%A_%a.err", "#SBATCH --time=02:00:00", "#SBATCH --partition=gpu",
                 "#SBATCH --gres=gpu:1", "#SBATCH --cpus-per-task=4", "echo setting up",
                 "#SBATCH --open-mode=append", "#SBATCH --requeue",
                 '  cmd=(/opt/tillsim/bin/tillsim run "$input" --backend cuda --output-dir output)',
                 '  scontrol requeue "$job"']:
        assert line in text.splitlines(), line
    for p in paths:
        assert f"  {p}" in text.splitlines()
    assert os.path.isdir("slurm") and os.access(script, os.X_OK)
    assert json.load(open("input/sw.sweep.json"))["output_dir"] == "output"
    text2 = open(sw.write_slurm("w.sbatch", max_wall=3300, resume=False, tillsim="tillsim")).read()
    assert '  cmd=(tillsim run "$input" --backend auto --output-dir output --max-wall 3300.0)' in text2.splitlines()
    assert "resume=0" in text2.splitlines()
    with pytest.raises(ValueError, match="^max_wall"):
        sw.write_slurm("d.sbatch", max_wall=0)
    assert "--array=0-5\n" in open(sw.write_slurm("b.sbatch", tillsim="tillsim")).read()
    with pytest.raises(ValueError, match="^max_parallel"):
        sw.write_slurm("c.sbatch", max_parallel=0)
    with pytest.raises(ValueError, match="^retries"):
        sw.write_slurm("c.sbatch", retries=-1)


def test_continuation_arguments_come_from_one_place(tmp_path, monkeypatch):
    """run.CONTINUE_ARGS reaches every continuation (the script's, continue_run's) and no fresh start."""
    import tillsim.run as tr
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tr, "CONTINUE_ARGS", ("--continue",))
    sw = Sweep("ct", make, {"mu": [0.3], "N": [1e4]})
    sw.write_inputs("input")
    lines = open(sw.write_slurm("ct.sbatch", tillsim="tillsim")).read().splitlines()
    assert '  cmd=(tillsim run "$input" --backend auto --output-dir output --continue)' in lines
    assert '  cmd=(tillsim run "$input" --backend auto --output-dir output)' in lines
    assert tr.run_command("t", "o/x.output00001.bin", continuing=True)[-1] == "--continue"
    assert "--continue" not in tr.run_command("t", "input/x.bin", max_wall=5)


def test_slurm_script_tillsim_path_is_absolute(tmp_path, monkeypatch):
    """By default the script calls this machine's program by its absolute path, not `tillsim` on
    the compute node's PATH."""
    monkeypatch.chdir(tmp_path)
    os.makedirs("bin")
    open("bin/tillsim", "w").write("#!/bin/sh\n")
    os.chmod("bin/tillsim", 0o755)
    monkeypatch.setenv("TILLSIM_BIN", "bin/tillsim")  # relative: written absolute
    sw = Sweep("ab", make, {"mu": [0.3], "N": [1e4]})
    sw.write_inputs("input")
    text = open(sw.write_slurm("ab.sbatch")).read()
    exe = str(tmp_path / "bin" / "tillsim")
    assert f'  cmd=({exe} run "$input" --backend auto --output-dir output)' in text.splitlines()
    monkeypatch.setenv("TILLSIM_BIN", str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="TILLSIM_BIN"):
        sw.write_slurm("ab2.sbatch")


# A stand-in for the program and for scontrol: `tillsim run INPUT ... --output-dir OUT` writes the next
# snapshot and the status file, advancing the step by $FAKE_ADVANCE (100), and exits with the next
# code of the file $FAKE_RCS (75: stopped at the wall limit, 0: finished, 3: failed, 2: bad input);
# each call is logged to $FAKE_LOG.  scontrol logs its arguments and exits with $FAKE_SCONTROL_RC.
FAKE_TILLSIM = r"""#!/bin/bash
input=$2; out=output
while [ $# -gt 0 ]; do [ "$1" = --output-dir ] && out=$2; shift; done
echo "tillsim $input" >>"$FAKE_LOG"
rc=$(head -n 1 "$FAKE_RCS"); sed -i 1d "$FAKE_RCS"
[ "$rc" = 2 ] && exit 2
name=$(basename "$input"); name=${name%.bin}; name=${name%.output*}
n=$(ls "$out/$name".output*.bin 2>/dev/null | wc -l)
step=$(sed -n 's/^step //p' "$out/$name.status" 2>/dev/null || true)
step=$(( ${step:-0} + ${FAKE_ADVANCE:-100} ))
snap=$(printf "%s/%s.output%05d.bin" "$out" "$name" "$n"); : >"$snap"
case $rc in 0) st="finished (t_end)";; 75) st="stopped (wall limit)";; *) st=running;; esac
printf "time %s\nt_end 1\npercent 0\nstep %s\nlast_file %s\nstate %s\nbackend cpu\n" "$step" "$step" "$snap" "$st" \
  >"$out/$name.status"
exit "$rc"
"""
FAKE_SCONTROL = """#!/bin/bash
echo "scontrol $*" >>"$FAKE_LOG"
exit "${FAKE_SCONTROL_RC:-0}"
"""


def _fake_cluster(tmp_path):
    os.makedirs(tmp_path / "bin", exist_ok=True)
    for name, text in (("tillsim", FAKE_TILLSIM), ("scontrol", FAKE_SCONTROL)):
        (tmp_path / "bin" / name).write_text(text)
        os.chmod(tmp_path / "bin" / name, 0o755)
    return str(tmp_path / "bin" / "tillsim")


def _task(script, tmp_path, task, rcs, restarts=0, **env):
    """Run the script as array task `task` of job 7 whose program exits with the codes rcs in turn;
    (exit status, the calls of the program and of scontrol, stdout + stderr)."""
    (tmp_path / "rcs").write_text("".join(f"{rc}\n" for rc in rcs))
    (tmp_path / "calls").write_text("")
    e = dict(os.environ, PATH=f"{tmp_path / 'bin'}:{os.environ['PATH']}", SLURM_ARRAY_TASK_ID=str(task),
             SLURM_ARRAY_JOB_ID="7", SLURM_JOB_ID=str(100 + task), SLURM_RESTART_COUNT=str(restarts),
             FAKE_RCS=str(tmp_path / "rcs"), FAKE_LOG=str(tmp_path / "calls"))
    e.update(env)
    r = subprocess.run(["bash", script], env=e, capture_output=True, text=True, cwd=tmp_path)
    return r.returncode, (tmp_path / "calls").read_text().splitlines(), r.stdout + r.stderr


def test_slurm_task_continues_after_wall_limit_and_skips_when_finished(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exe = _fake_cluster(tmp_path)
    sw = Sweep("fk", make, {"mu": [0.3, 0.5], "N": [1e4]})
    sw.write_inputs("input")
    script = sw.write_slurm("fk.sbatch", tillsim=exe, max_wall=60)
    # stopped at the wall limit: the task requeues itself (this array task only) and exits 0
    rc, calls, log = _task(script, tmp_path, 1, [75])
    assert rc == 0, log
    assert calls == ["tillsim input/fk-001.bin", "scontrol requeue 7_1"], log
    # the continuation starts from the newest snapshot (numeric order, past 00009)
    for k in range(2, 11):
        open(f"output/fk-001.output{k:05d}.bin", "w").close()
    rc, calls, log = _task(script, tmp_path, 1, [0], restarts=1)
    assert rc == 0 and calls == ["tillsim output/fk-001.output00010.bin"], log
    # finished: not run again, so its status file (and its last_file) stays as it was
    before = open("output/fk-001.status").read()
    assert "state finished (t_end)" in before
    rc, calls, log = _task(script, tmp_path, 1, [0], restarts=2)
    assert rc == 0 and calls == [] and "already finished (t_end)" in log, log
    assert open("output/fk-001.status").read() == before
    assert [r["state"] for r in sw.status()] == ["not started", "finished"]
    assert sw.status()[1]["attempts"] == 2
    # a task that is not a job-array task is refused with a message
    r = subprocess.run(["bash", script], capture_output=True, text=True,
                       env={k: v for k, v in os.environ.items() if not k.startswith("SLURM")})
    assert r.returncode != 0 and "submit it with sbatch" in r.stderr


def test_slurm_task_failures_are_not_retried_endlessly(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exe = _fake_cluster(tmp_path)
    sw = Sweep("fl", make, {"mu": [0.3, 0.5, 0.7], "N": [1e4]})
    sw.write_inputs("input")
    script = sw.write_slurm("fl.sbatch", tillsim=exe, max_wall=60, retries=1)
    # a failed run (exit 3) is requeued `retries` times, then ends with exit 3 (FAILED)
    rc, calls, log = _task(script, tmp_path, 0, [3])
    assert rc == 0 and calls == ["tillsim input/fl-000.bin", "scontrol requeue 7_0"], log
    rc, calls, log = _task(script, tmp_path, 0, [3], restarts=1)
    assert rc == 3 and calls == ["tillsim output/fl-000.output00000.bin"], log
    # bad input (exit 2) is never retried
    rc, calls, log = _task(script, tmp_path, 1, [2])
    assert rc == 2 and calls == ["tillsim input/fl-001.bin"], log
    assert [(r["state"], r["detail"]) for r in sw.status()][:2] == [("failed", "exit 3"), ("failed", "exit 2")]
    # a wall-limit stop without progress is not continued (it would loop for ever)
    rc, calls, log = _task(script, tmp_path, 2, [75], FAKE_ADVANCE="100")
    assert rc == 0, log
    rc, calls, log = _task(script, tmp_path, 2, [75], restarts=1, FAKE_ADVANCE="0")
    assert rc == 3 and calls == ["tillsim output/fl-002.output00000.bin"] and "no progress" in log, log
    # scontrol refusing the requeue leaves exit 75 (FAILED) with what to do
    rc, calls, log = _task(script, tmp_path, 2, [75], restarts=2, FAKE_SCONTROL_RC="1")
    assert rc == 75 and calls[-1] == "scontrol requeue 7_2" and "submit this script again" in log, log


# A stand-in for the program run on several inputs (an ensemble): `tillsim run A B ... --output-dir OUT
# [--continue]` reads a line of $FAKE_RCS, one code per member (0: finished, 75: stopped at the wall
# limit, 3: failed) or 2 alone (all refused), writes each member's next snapshot and status file as
# FAKE_TILLSIM does, and exits with the worst code (3, then 75, then 0); each call is logged.
FAKE_ENSEMBLE = r"""#!/bin/bash
shift; inputs=(); out=output; cont=""
while [ $# -gt 0 ] && [ "${1#--}" = "$1" ]; do inputs+=("$1"); shift; done
while [ $# -gt 0 ]; do [ "$1" = --output-dir ] && out=$2; [ "$1" = --continue ] && cont=" --continue"; shift; done
echo "tillsim ${inputs[*]}$cont" >>"$FAKE_LOG"
read -r -a rcs <"$FAKE_RCS"; sed -i 1d "$FAKE_RCS"
[ "${rcs[0]}" = 2 ] && exit 2
worst=0
for k in "${!inputs[@]}"; do
  rc=${rcs[$k]}; name=$(basename "${inputs[$k]}"); name=${name%.bin}
  n=$(ls "$out/$name".output*.bin 2>/dev/null | wc -l)
  step=$(sed -n 's/^step //p' "$out/$name.status" 2>/dev/null || true)
  step=$(( ${step:-0} + ${FAKE_ADVANCE:-100} ))
  snap=$(printf "%s/%s.output%05d.bin" "$out" "$name" "$n"); : >"$snap"
  case $rc in 0) st="finished (t_end)";; 75) st="stopped (wall limit)";; *) st="failed: watchdog";; esac
  printf "time %s\nt_end 1\npercent 0\nstep %s\nlast_file %s\nstate %s\nbackend cpu\n" "$step" "$step" "$snap" \
    "$st" >"$out/$name.status"
  if [ "$rc" = 3 ] || { [ "$rc" = 75 ] && [ "$worst" = 0 ]; }; then worst=$rc; fi
done
exit "$worst"
"""


def test_slurm_script_with_several_inputs_per_task(tmp_path, monkeypatch):
    """per_gpu=2: ceil(n/2) array tasks, each running its slice of inputs as one ensemble."""
    monkeypatch.chdir(tmp_path)
    sw = Sweep("pg", make, {"mu": [0.3, 0.5, 0.7], "N": [1e4]})
    sw.write_inputs("input")
    lines = open(sw.write_slurm("pg.sbatch", tillsim="tillsim", backend="cuda", max_wall=600, per_gpu=2,
                                gres="gpu:1")).read().splitlines()
    for line in ["#SBATCH --array=0-1", "#SBATCH --gres=gpu:1", "per_task=2  # inputs per array task: task T runs "
                 "inputs T*2 ...", '  cmd=(tillsim run "${todo_inputs[@]}" --backend cuda --output-dir output '
                 '--max-wall 600.0 --continue)',
                 '  cmd=(tillsim run "${todo_inputs[@]}" --backend cuda --output-dir output --max-wall 600.0)']:
        assert line in lines, line
    assert "#SBATCH --array=0-0" in open(sw.write_slurm("p3.sbatch", tillsim="tillsim", per_gpu=3)).read()
    assert "#SBATCH --array=0-2" in open(sw.write_slurm("p9.sbatch", tillsim="tillsim", per_gpu=1)).read()
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="^per_gpu"):
            sw.write_slurm("px.sbatch", per_gpu=bad)


def _fake_ensemble_cluster(tmp_path):
    exe = _fake_cluster(tmp_path)
    (tmp_path / "bin" / "tillsim").write_text(FAKE_ENSEMBLE)
    return exe


def _attempt_lines(name):
    return [" ".join(w for w in line.split() if not w.startswith("job=")) for line in open(f"output/{name}.attempts")]


def test_slurm_ensemble_task_continues_its_unfinished_members(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exe = _fake_ensemble_cluster(tmp_path)
    sw = Sweep("en", make, {"mu": [0.3, 0.5, 0.7], "N": [1e4]})
    sw.write_inputs("input")
    script = sw.write_slurm("en.sbatch", tillsim=exe, max_wall=60, per_gpu=2)
    # both stopped at the wall limit: one requeue of this array task
    rc, calls, log = _task(script, tmp_path, 0, ["75 75"])
    assert rc == 0 and calls == ["tillsim input/en-000.bin input/en-001.bin", "scontrol requeue 7_0"], log
    # one finishes, the other stops again: continued together, then the unfinished one alone
    rc, calls, log = _task(script, tmp_path, 0, ["0 75"], restarts=1)
    assert rc == 0 and calls == ["tillsim input/en-000.bin input/en-001.bin --continue", "scontrol requeue 7_0"], log
    rc, calls, log = _task(script, tmp_path, 0, ["0"], restarts=2)
    assert rc == 0 and calls == ["tillsim input/en-001.bin --continue"] and "finished" in log, log
    # finished: nothing runs, the status files stay as they were
    before = {n: open(f"output/{n}.status").read() for n in ("en-000", "en-001")}
    rc, calls, log = _task(script, tmp_path, 0, [], restarts=3)
    assert rc == 0 and calls == [] and "en-000 already finished (t_end)" in log, log
    assert before == {n: open(f"output/{n}.status").read() for n in ("en-000", "en-001")}
    # each member's attempts record its own end (not the program's worst)
    assert _attempt_lines("en-000") == ["start", "exit=75 step=100", "start", "exit=0 step=200"]
    assert _attempt_lines("en-001") == ["start", "exit=75 step=100", "start", "exit=75 step=200", "start",
                                        "exit=0 step=300"]
    # the last task has a slice of one
    rc, calls, log = _task(script, tmp_path, 1, ["0"])
    assert rc == 0 and calls == ["tillsim input/en-002.bin"], log
    rows = sw.status()
    assert [(r["state"], r["attempts"]) for r in rows] == [("finished", 2), ("finished", 3), ("finished", 1)]


def test_slurm_ensemble_task_retries_only_its_failed_members(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exe = _fake_ensemble_cluster(tmp_path)
    sw = Sweep("er", make, {"mu": [0.3, 0.5, 0.7, 0.9], "N": [1e4]})
    sw.write_inputs("input")
    script = sw.write_slurm("er.sbatch", tillsim=exe, max_wall=60, per_gpu=2, retries=1)
    # a failed member is retried (once) with the others; out of retries it drops out, the task
    # ends FAILED once the other is finished
    rc, calls, log = _task(script, tmp_path, 0, ["3 75"])
    assert rc == 0 and calls[-1] == "scontrol requeue 7_0", log
    rc, calls, log = _task(script, tmp_path, 0, ["3 75"], restarts=1)
    assert rc == 0 and calls == ["tillsim input/er-000.bin input/er-001.bin --continue", "scontrol requeue 7_0"], log
    rc, calls, log = _task(script, tmp_path, 0, ["0"], restarts=2)
    assert rc == 3 and calls == ["tillsim input/er-001.bin --continue"] and "er-000" in log, log
    assert [(r["state"], r["attempts"]) for r in sw.status()][:2] == [("failed", 2), ("finished", 3)]
    # a failure alone, out of retries: not requeued, exit 3
    rc, calls, log = _task(script, tmp_path, 1, ["3 0"])
    assert rc == 0 and calls[-1] == "scontrol requeue 7_1", log  # retry 1 of 1
    rc, calls, log = _task(script, tmp_path, 1, ["3"], restarts=1)
    assert rc == 3 and calls == ["tillsim input/er-002.bin --continue"], log
    # a new submission (another job) retries it again
    rc, calls, log = _task(script, tmp_path, 1, ["0"], SLURM_ARRAY_JOB_ID="8")
    assert rc == 0 and calls == ["tillsim input/er-002.bin --continue"], log


def test_slurm_ensemble_task_refused_or_stuck_ends(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exe = _fake_ensemble_cluster(tmp_path)
    sw = Sweep("es", make, {"mu": [0.3, 0.5], "N": [1e4]})
    sw.write_inputs("input")
    script = sw.write_slurm("es.sbatch", tillsim=exe, max_wall=60, per_gpu=2, retries=3)
    # bad input (exit 2): never retried, each member's attempt says so
    rc, calls, log = _task(script, tmp_path, 0, ["2"])
    assert rc == 2 and calls == ["tillsim input/es-000.bin input/es-001.bin"], log
    assert [(r["state"], r["detail"]) for r in sw.status()] == [("failed", "exit 2")] * 2
    # stopped at the wall limit without progress: not continued (it would loop for ever)
    rc, calls, log = _task(script, tmp_path, 0, ["75 75"])
    assert rc == 0, log
    rc, calls, log = _task(script, tmp_path, 0, ["75 75"], restarts=1, FAKE_ADVANCE="0")
    assert rc == 3 and len(calls) == 1 and "no progress" in log, log
    # scontrol refusing the requeue leaves exit 75 (FAILED) with what to do
    rc, calls, log = _task(script, tmp_path, 0, ["75 75"], restarts=2, FAKE_SCONTROL_RC="1")
    assert rc == 75 and calls[-1] == "scontrol requeue 7_0" and "submit this script again" in log, log


def test_status_collect_and_cli(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sw = Sweep("st", make, {"mu": [0.3, 0.5, 0.7, 0.9], "N": [1e4]})
    paths = sw.write_inputs("input")
    os.makedirs("output")

    def fake_run(i, k, state, t):  # task i's input as its snapshot k, with a status file
        snap = f"output/st-{i:03d}.output{k:05d}.bin"
        s = tf.read(paths[i])
        s["time/t"] = np.array(t)
        s["time/step"] = np.array(k * 100, dtype=np.int64)
        tf.write(snap, s)
        open(f"output/st-{i:03d}.status", "w").write(
            f"time {t}\nt_end 0.002\npercent 50\nstep {k * 100}\nlast_file {snap}\nstate {state}\nbackend cpu\n")
    fake_run(0, 2, "finished (t_end)", 0.002)
    fake_run(1, 1, "stopped (wall limit)", 0.001)
    fake_run(2, 1, "failed (watchdog at step 100)", 0.001)
    rows = sw.status()
    assert [r["state"] for r in rows] == ["finished", "stopped (wall limit)", "failed", "not started"]
    assert rows[0]["t"] == 0.002 and rows[0]["step"] == 200 and rows[0]["last_file"] == "output/st-000.output00002.bin"
    assert rows[1]["mu"] == 0.5 and rows[2]["detail"] == "watchdog at step 100" and rows[3]["t"] is None
    fake_run(3, 4, "finished (strain rate)", 0.0015)
    got = sw.collect(fields=["material/mu", "walls/top/sigma0"],
                     fn=lambda sec, row: {"n": len(sec["grains/x"]), "mu2": 2 * row["mu"]})
    assert [(r["index"], r["t"], r["step"], r["material/mu"], r["n"]) for r in got] == [
        (0, 0.002, 200, 0.3, 4), (3, 0.0015, 400, 0.9, 4)]
    assert got[1]["mu2"] == 1.8 and got[1]["file"] == "output/st-003.output00004.bin"
    arr = sw.collect(fields=["material/mu"], as_array=True)
    assert arr.dtype.names[:4] == ("index", "name", "mu", "N") and list(arr["material/mu"]) == [0.3, 0.9]
    with pytest.raises(ValueError, match="^collect: fields: 'nope'"):
        sw.collect(fields=["nope"])
    # the same from a manifest, and from the shell
    again = Sweep.load("input/st.sweep.json")
    assert again.status() == sw.status() and again.tasks == sw.tasks
    r = subprocess.run([sys.executable, "-m", "tillsim.sweep", "status", "input"], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=PYDIR))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].split() == ["index", "name", "mu", "N", "state", "t", "t_end", "step", "last_file"]
    assert lines[2].split()[:5] == ["1", "st-001", "0.5", "10000", "stopped"]
    assert lines[-1] == "st: 4 tasks: stopped (wall limit) 1, finished 2, failed 1"
    r = subprocess.run([sys.executable, "-m", "tillsim.sweep", "status", "output"], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=PYDIR))
    assert r.returncode == 2 and r.stderr.startswith("tillsim.sweep: output: no sweep manifest")


def test_sweep_checks(tmp_path):
    with pytest.raises(ValueError, match="^name"):
        Sweep("bad name", make, {"mu": [0.1]})
    sw = Sweep("ok", make, {"mu": [0.1], "N": [1.0]})
    with pytest.raises(ValueError, match="write_inputs"):
        sw.write_slurm(str(tmp_path / "x.sbatch"))
    sw2 = Sweep("ok", lambda name, **kw: 3, {"a": [1]})
    with pytest.raises(ValueError, match="^make must return"):
        sw2.write_inputs(str(tmp_path / "in"))


def make_long(name, mu, N):  # 442 steps: three chunks (200, 200, 42) when every chunk hits --max-wall
    sim = make(name, mu, N)
    sim.set_time(t_end=0.0006, file_dt=0.0006)
    return sim


def test_run_local(tmp_path):
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    os.chdir(tmp_path)
    sw = Sweep("loc", make, {"mu": [0.3, 0.5], "N": [1e3]})
    sw.write_inputs("input")
    res = sw.run_local(backend="cpu", quiet=True, threads=1)
    assert sorted(res) == [0, 1]
    for i in (0, 1):
        assert res[i] and res[i][-1].endswith(f"loc-{i:03d}.output00002.bin")
    # a task whose input the program refuses (exit 2) shows as failed; keep_going runs the others
    bad = Sweep("bad", make, {"mu": [0.3, 0.5], "N": [1e3]})
    bad.write_inputs("input")
    open("input/bad-000.bin", "wb").write(b"not a tillsim file")
    res = bad.run_local(backend="cpu", quiet=True, threads=1, keep_going=True)
    assert isinstance(res[0], RunError) and res[0].returncode == 2 and res[1][-1].endswith("bad-001.output00002.bin")
    assert [(r["state"], r["detail"]) for r in bad.status()] == [("failed", "exit 2"), ("finished", "t_end")]


def test_run_local_continues_after_wall_limit(tmp_path):
    """Every 200-step chunk ends on the wall limit: run_local continues each task until it is
    finished, to the same final state as an uninterrupted run; a finished task is not run again."""
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    os.chdir(tmp_path)
    sw = Sweep("wl", make_long, {"mu": [0.3, 0.5], "N": [1e3]})
    sw.write_inputs("input")
    res = sw.run_local(backend="cpu", quiet=True, threads=1, max_wall=1e-6)
    ref = Sweep("wl", make_long, {"mu": [0.3, 0.5], "N": [1e3]})
    ref.write_inputs("input")
    ref_res = ref.run_local(backend="cpu", quiet=True, threads=1, output_dir="ref")
    for i in (0, 1):
        final, want = tf.read(res[i][-1]), tf.read(ref_res[i][-1])
        assert sorted(final) == sorted(want)
        for key in want:  # the same state, bit for bit (the snapshot numbers differ: each stop adds one)
            if key != "time/file_index":
                assert np.array_equal(final[key], want[key]), key
        rows = sw.status("output")
        assert rows[i]["state"] == "finished" and rows[i]["attempts"] >= 3, rows[i]
    status = open("output/wl-000.status").read()
    snaps = sorted(os.listdir("output"))
    again = sw.run_local(backend="cpu", quiet=True, threads=1, max_wall=1e-6)
    assert again == res and sorted(os.listdir("output")) == snaps and open("output/wl-000.status").read() == status


def test_run_local_per_process_runs_groups_as_ensembles_to_the_bits_of_single_runs(tmp_path):
    """Three tasks in groups of two (one program per group): every 200-step chunk ends on the wall
    limit, so each group is continued until its tasks are finished, to the states of the tasks run
    one by one; a finished group is not run again; a refused input refuses its own group only."""
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    os.chdir(tmp_path)
    grid = {"mu": [0.3, 0.4, 0.5], "N": [1e3]}
    sw = Sweep("grp", make_long, grid)
    sw.write_inputs("input")
    res = sw.run_local(backend="cpu", quiet=True, threads=1, max_wall=1e-6, per_process=2)
    ref = Sweep("grp", make_long, grid)
    ref.write_inputs("input")
    want = ref.run_local(backend="cpu", quiet=True, threads=1, output_dir="ref")
    rows = sw.status("output")
    for i in range(3):
        final, expect = tf.read(res[i][-1]), tf.read(want[i][-1])
        for key in expect:  # bit for bit (the snapshot numbers differ: each stop adds one)
            if key != "time/file_index":
                assert np.array_equal(final[key], expect[key]), (i, key)
        assert rows[i]["state"] == "finished" and rows[i]["attempts"] >= 3, rows[i]
    assert open("output/grp-000.attempts").read().splitlines()[1].startswith("exit=75 ")  # its own end, not the group's
    snaps = sorted(os.listdir("output"))
    assert sw.run_local(backend="cpu", quiet=True, threads=1, per_process=2) == res
    assert sorted(os.listdir("output")) == snaps

    bad = Sweep("bg", make, grid)
    bad.write_inputs("input")
    open("input/bg-001.bin", "wb").write(b"not a tillsim file")
    res = bad.run_local(backend="cpu", quiet=True, threads=1, keep_going=True, per_process=2)
    assert all(isinstance(res[i], RunError) and res[i].returncode == 2 for i in (0, 1)), res
    assert "bg-001.bin" in str(res[0]) and res[2][-1].endswith("bg-002.output00002.bin")
    with pytest.raises(ValueError, match="per_process"):
        bad.run_local(per_process=0)
