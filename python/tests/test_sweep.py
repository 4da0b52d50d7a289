"""The Ray driver (`python -m metaprl.sweep`): on a local Ray instance the smallest profile's
eval.csv is byte-identical to `metaprl reproduce` run directly, even when runs' processes are
killed mid-run; the retry rules on a stand-in for Ray; the errors before anything is written.
The Ray tests are skipped where Ray is not installed (CI installs it)."""

from __future__ import annotations

import json
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from metaprl import sweep

# The paper's four methods (7 runs on Hanoi): the sweep machinery, not every baseline.
ARGS = ["--profile", "smoke", "--envs", "hanoi", "--methods", "ppo,reptile-ppo,reptile-prl,reptile-prl-gru"]

# A stand-in for `metaprl` that, on the first attempt of the runs it is told about, stops the
# real process as soon as the run has begun (its config.toml is written): SIGKILL (as the
# out-of-memory killer) or SIGTERM (as a batch scheduler; the CLI saves a resumable checkpoint
# and exits 143). What happened is written to MARKS/ID.json.
STOPPER = """\
#!{python}
import json, os, signal, subprocess, sys, time
COMMAND, MARKS, STOPS = {command!r}, {marks!r}, {stops!r}
args = sys.argv[1:]
run = args[args.index("--run") + 1] if "--run" in args else None
mark = os.path.join(MARKS, f"{{run}}.json")
if run not in STOPS or os.path.exists(mark):
    os.execv(COMMAND[0], [*COMMAND, *args])
run_dir = os.path.join(args[args.index("--out") + 1], "runs", run)
child = subprocess.Popen([*COMMAND, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
while not os.path.exists(os.path.join(run_dir, "config.toml")) and child.poll() is None:
    time.sleep(0.002)
alive = child.poll() is None
child.send_signal(getattr(signal, STOPS[run]))
code = child.wait()
with open(mark, "w") as f:
    json.dump({{"alive": alive, "code": code, "resumable": os.path.exists(os.path.join(run_dir, "resume.safetensors")),
               "stderr": child.stderr.read().decode()}}, f)
if code < 0:  # die of the same signal, so the driver sees what the real process saw
    os.kill(os.getpid(), -code)
sys.exit(code)
"""


def stopper(tmp_path, command, stops: dict[str, str]) -> tuple[str, Path]:
    """The stand-in's path and the directory of its marks."""
    marks = tmp_path / "marks"
    marks.mkdir()
    path = tmp_path / "metaprl-stopper"
    path.write_text(STOPPER.format(python=sys.executable, command=command, marks=str(marks), stops=stops))
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return str(path), marks


def test_ray_sweep_with_killed_runs_equals_reproduce(tmp_path, metaprl_command):
    pytest.importorskip("ray")
    direct, swept = tmp_path / "direct", tmp_path / "swept"
    subprocess.run([*metaprl_command, "reproduce", *ARGS, "--out", str(direct)], check=True, capture_output=True)
    ids = sweep.plan(metaprl_command, ARGS, str(tmp_path / "plan"))
    assert len(ids) == 7
    killed = ids[0]
    stopped = next(i for i in ids if "reptile-ppo" in i)
    command, marks = stopper(tmp_path, metaprl_command, {killed: "SIGKILL", stopped: "SIGTERM"})
    log: list[str] = []
    result = sweep.sweep(ARGS, str(swept), command=command, num_cpus=2, log=log.append)
    assert result["runs"] == ids
    assert (swept / "eval.csv").read_bytes() == (direct / "eval.csv").read_bytes()
    assert (swept / "report.md").exists()

    kill = json.loads((marks / f"{killed}.json").read_text())
    assert kill["alive"] and kill["code"] == -9
    stop = json.loads((marks / f"{stopped}.json").read_text())
    assert stop["alive"] and stop["code"] == 143 and stop["resumable"], stop
    assert "interrupted: resumable checkpoint saved" in stop["stderr"]
    retried = [line for line in log if "attempt 2 of 4 continues it" in line]
    assert sorted(retried) == sorted([
        f"{killed} was killed by SIGKILL; attempt 2 of 4 continues it",
        f"{stopped} stopped on SIGTERM (exit status 143, its checkpoint saved); attempt 2 of 4 continues it",
    ]), log
    assert sum("finished" in line for line in log) == 7
    print("\n".join(log), f"\nray sweep: {len(ids)} runs in {result['seconds']:.1f} s", sep="")


class StandInRay:
    """Ray's `remote`/`wait`/`get` run in order in this process, each run's attempts taking
    their exit statuses from `outcomes` (the last one repeats)."""

    class exceptions:
        RayError = RuntimeError

    def __init__(self, outcomes: dict[str, list[int]]):
        self.outcomes = outcomes
        self.attempts: dict[str, int] = {}

    def remote(self, **options):
        assert options["num_cpus"] == 1
        ray = self

        class Task:
            def __init__(self, fn):
                assert fn is sweep.run_task

            def remote(self, command, args, out, run_id):
                n = ray.attempts.get(run_id, 0)
                ray.attempts[run_id] = n + 1
                codes = ray.outcomes[run_id]
                code = codes[min(n, len(codes) - 1)]
                return lambda: (code, f"{run_id} attempt {n + 1} ended {code}")

        return Task

    def wait(self, refs, num_returns):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        return ref()


def test_died_runs_are_retried_a_bounded_number_of_times_and_exit_2_never():
    outcomes = {"ok": [0], "died-once": [-9, 0], "interrupted": [143, 0], "bad-config": [2], "always-dies": [-9]}
    ray = StandInRay(outcomes)
    log: list[str] = []
    failed = sweep._run_all(ray, list(outcomes), None, ARGS, "out", 3, log.append)
    assert ray.attempts == {"ok": 1, "died-once": 2, "interrupted": 2, "bad-config": 1, "always-dies": 4}
    assert failed == {"bad-config": "bad-config attempt 1 ended 2", "always-dies": "always-dies attempt 4 ended -9"}
    assert sum("finished" in line for line in log) == 3
    ray = StandInRay({"x": [-9]})
    assert sweep._run_all(ray, ["x"], None, ARGS, "out", 0, log.append) == {"x": "x attempt 1 ended -9"}


def test_exit_reasons_name_the_signal():
    assert sweep._exit_reason(-9) == "was killed by SIGKILL"
    assert sweep._exit_reason(130) == "stopped on SIGINT (exit status 130, its checkpoint saved)"
    assert sweep._exit_reason(2) == "exited with status 2"


def test_plan_only_lists_the_runs_without_ray(tmp_path, metaprl_command, capsys):
    out = tmp_path / "plan"
    assert sweep.main(["--plan-only", "--out", str(out), "--", *ARGS]) == 0
    listed = capsys.readouterr().out.split()
    expected = subprocess.run([*metaprl_command, "reproduce", *ARGS, "--out", str(tmp_path / "cli"), "--plan-only"],
                              check=True, capture_output=True, text=True).stdout.split()
    assert listed == expected and len(listed) == 7
    assert json.loads((out / "plan.json").read_text())["profile"] == "smoke"


@pytest.mark.parametrize("flag", ["--plan-only", "--run=hanoi1-ppo-s0", "--out", "--collect"])
def test_the_drivers_own_flags_after_the_separator_are_errors(tmp_path, flag, capsys):
    out = tmp_path / "x"
    assert sweep.main(["--out", str(out), "--", *ARGS, flag]) == 2
    assert "the driver passes --out, --plan-only, --run, --collect" in capsys.readouterr().err
    assert not out.exists()


def test_bad_reproduce_arguments_and_a_missing_executable_are_errors(tmp_path, capsys):
    assert sweep.main(["--plan-only", "--out", str(tmp_path / "x"), "--", "--envs", "maze"]) == 2
    assert "unknown environment family 'maze'" in capsys.readouterr().err
    missing = tmp_path / "no-such-metaprl"
    assert sweep.main(["--plan-only", "--metaprl", str(missing), "--out", str(tmp_path / "x")]) == 2
    assert f"error: cannot run `{missing} reproduce" in capsys.readouterr().err


def test_the_address_is_checked_before_anything_is_written(tmp_path, monkeypatch, capsys):
    ray = pytest.importorskip("ray")
    out = tmp_path / "x"
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "grpc", None)  # Ray without its client extra
        assert sweep.main(["--address", "ray://head:10001", "--out", str(out), "--", *ARGS]) == 2
    err = capsys.readouterr().err
    assert "joining ray://head:10001 needs Ray's client, not installed: pip install 'metaprl[ray]'" in err
    assert not out.exists()

    def refused(*args, **kwargs):
        raise ConnectionError("could not connect")

    monkeypatch.setattr(ray, "init", refused)
    assert sweep.main(["--address", "head:6379", "--out", str(out), "--", *ARGS]) == 2
    assert "cannot join the Ray cluster at head:6379: could not connect" in capsys.readouterr().err
    assert not out.exists()


def test_the_stopper_is_a_faithful_stand_in(tmp_path, metaprl_command):
    # Without runs to stop it is the CLI itself (the sweep test's comparison rests on this).
    command, _ = stopper(tmp_path, metaprl_command, {})
    ours = subprocess.run([command, "--version"], capture_output=True, text=True)
    theirs = subprocess.run([*metaprl_command, "--version"], capture_output=True, text=True)
    assert (ours.returncode, ours.stdout) == (theirs.returncode, theirs.stdout)
    assert ours.returncode == 0 and ours.stdout.startswith("metaprl ")
