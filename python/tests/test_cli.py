"""The `metaprl` command the package installs (`metaprl.cli`): the Rust CLI run in the Python
process, with the binary's exit statuses, signals and closed pipes."""

from __future__ import annotations

import importlib.metadata
import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import metaprl

PACKAGE_CLI = [sys.executable, "-m", "metaprl"]


def entry_point() -> str:
    """The installed `metaprl` script of this interpreter's environment."""
    script = Path(sys.executable).parent / "metaprl"
    found = str(script) if script.exists() else shutil.which("metaprl")
    assert found, "the package's `metaprl` entry point is not installed"
    return found


def test_version_is_the_packages_and_the_clis():
    assert metaprl.__version__ == importlib.metadata.version("metaprl")
    done = subprocess.run([entry_point(), "--version"], capture_output=True, text=True)
    assert (done.returncode, done.stdout) == (0, f"metaprl {metaprl.__version__}\n")


def test_help_and_usage_errors_exit_as_the_binary_does():
    done = subprocess.run([entry_point(), "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.startswith("Meta-reinforcement learning of programmatic policies")
    assert "Usage: metaprl <COMMAND>" in done.stdout and "reproduce" in done.stdout
    done = subprocess.run([*PACKAGE_CLI, "solve"], capture_output=True, text=True)
    assert done.returncode == 2 and "Usage: metaprl solve" in done.stderr
    done = subprocess.run([*PACKAGE_CLI, "solve", "maze:2"], capture_output=True, text=True)
    assert (done.returncode, done.stdout) == (2, "") and done.stderr.startswith("error: ")
    assert "Traceback" not in done.stderr


def test_the_entry_point_and_python_m_metaprl_are_the_cli():
    script = subprocess.run([entry_point(), "solve", "hanoi:3", "--json"], capture_output=True, text=True)
    module = subprocess.run([*PACKAGE_CLI, "solve", "hanoi:3", "--json"], capture_output=True, text=True)
    assert (script.returncode, script.stdout) == (module.returncode, module.stdout)
    assert json.loads(script.stdout) == {
        "env": "hanoi:3", "seed": 0, "steps": 7, "return": 113.0, "optimal_steps": 7, "terminated": True,
    }


def test_a_closed_pipe_ends_quietly_with_status_0():
    cli = subprocess.Popen([entry_point(), "solve", "hanoi:12"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert cli.stdout is not None and cli.stderr is not None
    first = cli.stdout.readline()
    cli.stdout.close()  # hanoi:12 prints 4095 steps: the CLI writes on into the closed pipe
    assert re.match(rb"^ *1  \S+ +reward -1", first), first
    assert cli.wait(timeout=60) == 0
    assert cli.stderr.read() == b""


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signals_save_a_checkpoint_and_exit_128_plus_the_signal(tmp_path, sig, status):
    run = tmp_path / "run"
    cli = subprocess.Popen(
        [entry_point(), "train", "--env", "hanoi:3", "--steps", "10000000", "--checkpoint-every", "1", "--out", str(run)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 60
    while not (run / "metrics.csv").exists() or len((run / "metrics.csv").read_text().splitlines()) < 2:
        assert cli.poll() is None and time.monotonic() < deadline, cli.communicate()
        time.sleep(0.01)
    cli.send_signal(sig)
    _, err = cli.communicate(timeout=60)
    assert cli.returncode == status, err
    assert "interrupted: resumable checkpoint saved" in err and "Traceback" not in err
    assert (run / "resume.safetensors").exists()
