"""Run a `metaprl reproduce` plan on a Ray cluster: every planned run is one Ray task (one CPU
each, retried if its node is lost), all writing into one shared output directory; then the
results are collected into `eval.csv`, the figures and `report.md` exactly as `reproduce` run
directly would write them (runs are independent and seeded, and a run interrupted anywhere is
continued or redone by the next attempt).

    python -m metaprl.sweep --address ray://head:10001 --out /shared/paper -- \\
        --profile paper --envs hanoi,stacking,hiking --seeds 5

Everything after `--` is passed to `metaprl reproduce`; the `metaprl` binary must be on PATH on
every node (or named with --metaprl) and OUT must be the same shared path on every node.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time


def reproduce(binary: str, args: list[str], out: str, *extra: str) -> str:
    """`metaprl reproduce ARGS --out OUT EXTRA`; its stdout, or an error with its stderr."""
    cmd = [binary, "reproduce", *args, "--out", out, *extra]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
    return done.stdout


def plan(binary: str, args: list[str], out: str) -> list[str]:
    """The plan's run ids (and its plan.json written into OUT)."""
    return reproduce(binary, args, out, "--plan-only").split()


def sweep(args: list[str], out: str, binary: str = "metaprl", address: str | None = None,
          num_cpus: int | None = None, retries: int = 3) -> dict:
    """Plan, run every run as a Ray task, collect; returns what happened (ids, seconds)."""
    import ray

    start = time.monotonic()
    ids = plan(binary, args, out)
    if address is None:
        ray.init(num_cpus=num_cpus, include_dashboard=False)
    else:
        ray.init(address=address)
    try:
        # One CPU per run (each is single-threaded); `max_retries` re-runs a task whose worker or
        # node died, and the rerun continues the run from its resumable state.
        @ray.remote(num_cpus=1, max_retries=retries)
        def run(run_id: str) -> str:
            reproduce(binary, args, out, "--run", run_id)
            return run_id

        finished = ray.get([run.remote(i) for i in ids])
    finally:
        ray.shutdown()
    summary = reproduce(binary, args, out, "--collect").strip()
    return {"runs": finished, "seconds": time.monotonic() - start, "collect": summary}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m metaprl.sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--address", help="the Ray cluster to join (default: start a local one)")
    parser.add_argument("--num-cpus", type=int, help="CPUs of a local Ray instance")
    parser.add_argument("--out", required=True, help="the shared output directory")
    parser.add_argument("--metaprl", default="metaprl", help="the metaprl binary on every node")
    parser.add_argument("--retries", type=int, default=3, help="re-runs of a task whose node is lost")
    parser.add_argument("reproduce_args", nargs=argparse.REMAINDER,
                        help="arguments of `metaprl reproduce` (after --)")
    ns = parser.parse_args(argv)
    rest = ns.reproduce_args[1:] if ns.reproduce_args[:1] == ["--"] else ns.reproduce_args
    try:
        result = sweep(rest, ns.out, ns.metaprl, ns.address, ns.num_cpus, ns.retries)
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{len(result['runs'])} runs in {result['seconds']:.0f} s; {result['collect']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
