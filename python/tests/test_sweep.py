"""The Ray driver (`python -m metaprl.sweep`) on a local Ray instance: the smallest profile's
eval.csv is byte-identical to `metaprl reproduce` run directly. Skipped where Ray is not
installed (CI installs it)."""

from __future__ import annotations

import subprocess

import pytest

ray = pytest.importorskip("ray")

from metaprl import sweep  # noqa: E402

ARGS = ["--profile", "smoke", "--envs", "hanoi"]


def test_ray_sweep_equals_reproduce(tmp_path, metaprl_bin):
    direct, swept = tmp_path / "direct", tmp_path / "swept"
    subprocess.run([metaprl_bin, "reproduce", *ARGS, "--out", str(direct)], check=True, capture_output=True)
    result = sweep.sweep(ARGS, str(swept), binary=metaprl_bin, num_cpus=2)
    assert len(result["runs"]) == 7
    assert (swept / "eval.csv").read_bytes() == (direct / "eval.csv").read_bytes()
    assert (swept / "report.md").exists()
    print(f"ray sweep: {len(result['runs'])} runs in {result['seconds']:.1f} s")


def test_bad_reproduce_arguments_are_errors(tmp_path, metaprl_bin, capsys):
    code = sweep.main(["--out", str(tmp_path / "x"), "--metaprl", metaprl_bin, "--", "--envs", "maze"])
    assert code == 2
    assert "unknown environment family 'maze'" in capsys.readouterr().err
