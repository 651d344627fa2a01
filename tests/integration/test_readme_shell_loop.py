"""The README's shell loop (ask / execute / tell) run as written: 20 trials, rewards below 1e-4
in magnitude printed in scientific notation, one trial unsafe to execute (told with --fail), a
SIGKILL of the loop in the middle, a tell that fails (the loop stops instead of re-executing the
same motion for ever), then the loop run again to the end."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from torchlatent import Study
from torchlatent.study.records import read_history_csv

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cli"))
from test_study_commands import write_demos  # noqa: E402

LOOP = """\
while read -r trial phase file < <(torchlatent ask runs/robot --out next.csv); do
    if reward=$(./execute_on_robot.sh "$file"); then     # your script: writes executed.csv, prints R
        torchlatent tell runs/robot "$trial" "$reward" --executed executed.csv || break
    else
        torchlatent tell runs/robot "$trial" --fail "the robot script exited with $?" || break
    fi
done
"""

ROBOT = """\
#!{python}
# A stand-in for a robot: executes the trajectory exactly, reward -1e-5 * (1 + |q_end|^2);
# trial 5 is refused as unsafe; with ./garbage present it prints a word instead of a number.
import csv, os, sys
rows = list(csv.reader(open(sys.argv[1])))
with open("executed.csv", "w") as f:
    f.write("\\n".join(",".join(r) for r in rows) + "\\n")
with open("trials.log", "a") as log:
    log.write(sys.argv[1] + "\\n")
if os.path.exists("unsafe") and open("unsafe").read() == open(sys.argv[1]).read():
    sys.exit(3)
if os.path.exists("garbage"):
    print("oops")
    sys.exit(0)
end = [float(v) for v in rows[-1][1:]]
print(repr(-1e-5 * (1.0 + sum(v * v for v in end))))
"""


def run_loop(folder: Path, env: dict) -> subprocess.Popen:
    return subprocess.Popen(["bash", "-c", LOOP], cwd=folder, env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finished(folder: Path) -> int:
    path = folder / "runs" / "robot" / "rollouts.jsonl"
    return path.read_text().count("\n") if path.exists() else 0


@pytest.mark.slow
def test_the_readme_loop_survives_a_kill_a_failed_trial_and_a_bad_tell(tmp_path):
    demos, rewards = write_demos(tmp_path)
    robot = tmp_path / "execute_on_robot.sh"
    robot.write_text(ROBOT.format(python=sys.executable))
    robot.chmod(0o755)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}", "OMP_NUM_THREADS": "1"}
    config = Path("experiments/configs/feeding.yaml").resolve()
    subprocess.run(["torchlatent", "study", str(config), "task.name=external", f"task.demos={demos}",
                    f"task.demo_rewards={rewards}", "task.n_demos=0", "output.dir=runs/robot", "method.name=reps",
                    "method.n_seed=3",
                    "method.n_basis=5", "budget=17"], cwd=tmp_path, env=env, check=True, capture_output=True)
    run = tmp_path / "runs" / "robot"

    loop = run_loop(tmp_path, env)  # killed in the middle
    deadline = time.monotonic() + 900
    while finished(tmp_path) < 5 and loop.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(loop.pid, signal.SIGKILL)
    loop.wait()
    killed_at = finished(tmp_path)
    assert 5 <= killed_at < 20

    executed = len((tmp_path / "trials.log").read_text().splitlines())
    (tmp_path / "garbage").touch()  # the next tell fails: the loop must stop, not re-execute for ever
    loop = run_loop(tmp_path, env)
    _, err = loop.communicate(timeout=900)
    assert "reward must be a number, got 'oops'" in err
    assert finished(tmp_path) == killed_at
    assert len((tmp_path / "trials.log").read_text().splitlines()) == executed + 1  # one execution, then a stop
    (tmp_path / "garbage").unlink()

    study = Study.load(run, read_only=True)  # the motion of the next trial is refused as unsafe
    (tmp_path / "unsafe").write_text((tmp_path / "next.csv").read_text())
    unsafe = study.pending[0].number
    loop = run_loop(tmp_path, env)
    loop.communicate(timeout=1800)
    assert loop.returncode == 0 and finished(tmp_path) == 20

    study = Study.load(run, read_only=True)
    assert sorted(t.number for t in study.trials) == list(range(20)) and not study.pending
    assert [t.number for t in study.trials if t.state == "failed"] == [unsafe]
    for t in study.trials:
        if t.state == "complete":
            end = t.trajectory[-1].tolist()
            assert t.reward == -1e-5 * (1.0 + sum(v * v for v in end)) and abs(t.reward) < 1e-4
    rows = [r for r in read_history_csv(run / "history.csv") if r["phase"] != "demo"]
    assert [r["rollout"] for r in rows] == [t.number for t in study.trials]
    assert [r["state"] for r in rows].count("failed") == 1 and rows[[r["rollout"] for r in rows].index(unsafe)][
        "reward"] is None
