"""Run a `metaprl reproduce` plan on a Ray cluster: every planned run is one Ray task (one CPU
each), all writing into one shared output directory; then the results are collected into
`eval.csv`, the figures and `report.md` exactly as `reproduce` run directly would write them
(runs are independent and seeded, and a run interrupted anywhere is continued by the next
attempt from its last checkpoint).

    pip install './python[ray]'
    python -m metaprl.sweep --address ray://head:10001 --out /shared/paper -- \\
        --profile paper --envs hanoi,stacking,hiking --seeds 5

Everything after `--` is passed to `metaprl reproduce`. Every node runs the `metaprl` of its
own installed package (or METAPRL_BIN there, or --metaprl), and OUT must be the same shared
path on every node. A run whose process dies (a signal such as the out-of-memory killer's, a
lost node, a crash) is run again, up to --retries times, continuing from its checkpoint; a run
that fails with exit status 2 (bad input: it would fail again) is not, and the sweep ends with
its message after the other runs, without collecting. The cluster is joined before anything is
written; --plan-only writes the plan and lists its run ids without Ray.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from metaprl import cli

# What the driver passes to `metaprl reproduce` itself.
_DRIVER_FLAGS = ("--out", "--plan-only", "--run", "--collect")
# The exit status of `metaprl` for bad input: deterministic, so never retried.
_USER_ERROR = 2


class SweepError(RuntimeError):
    """What ends a sweep, with the message for the user (the driver exits 2)."""


def _exit_reason(code: int) -> str:
    """How a `metaprl` process ended, in words."""
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    if code > 128 and code - 128 in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        return f"stopped on {signal.Signals(code - 128).name} (exit status {code}, its checkpoint saved)"
    return f"exited with status {code}"


def reproduce(command: Sequence[str], args: Sequence[str], out: str, *extra: str) -> tuple[int, str]:
    """`metaprl reproduce ARGS --out OUT EXTRA`: (0, its stdout), or (its exit status, a message
    with the command, how it ended and its stderr). A signal's status is negative."""
    cmd = [*command, "reproduce", *args, "--out", out, *extra]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as e:  # no such executable: as deterministic as bad input
        return _USER_ERROR, f"cannot run `{shlex.join(cmd)}`: {e}"
    if done.returncode == 0:
        return 0, done.stdout
    return done.returncode, f"`{shlex.join(cmd)}` {_exit_reason(done.returncode)}:\n{done.stderr.strip()}"


def _checked(result: tuple[int, str]) -> str:
    code, text = result
    if code != 0:
        raise SweepError(text)
    return text


def plan(command: Sequence[str], args: Sequence[str], out: str) -> list[str]:
    """The plan's run ids (and its plan.json written into OUT)."""
    return _checked(reproduce(command, args, out, "--plan-only")).split()


def run_task(command: Sequence[str] | None, args: Sequence[str], out: str, run_id: str) -> tuple[int, str]:
    """One run, as a Ray task runs it on its node: `reproduce --run ID` (which continues the run
    from its checkpoint if an earlier attempt was stopped). `command=None` is this node's CLI."""
    return reproduce(cli.command() if command is None else command, args, out, "--run", run_id)


def _has_ray_client() -> bool:
    try:
        import grpc  # noqa: F401  (what ray[client] adds to Ray)
    except ImportError:
        return False
    return True


def _connect(address: str | None, num_cpus: int | None) -> Any:
    """Ray, joined to the cluster at `address` or started locally: a `SweepError` if it can't."""
    try:
        import ray
    except ImportError:
        raise SweepError("the sweep driver needs Ray: pip install 'metaprl[ray]'") from None
    if address is not None and address.startswith("ray://") and not _has_ray_client():
        raise SweepError(f"joining {address} needs Ray's client, not installed: pip install 'metaprl[ray]' (ray[client])")
    try:
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False)
        else:
            ray.init(address=address)
    except Exception as e:  # Ray raises ConnectionError, RuntimeError, ValueError, ...
        raise SweepError(f"cannot join the Ray cluster at {address}: {e}") from None
    return ray


def _run_all(
    ray: Any, ids: list[str], command: Sequence[str] | None, args: Sequence[str], out: str,
    retries: int, log: Callable[[str], None],
) -> dict[str, str]:
    """Every run as a Ray task, a died one again up to `retries` times; the failed runs' messages."""
    # Ray itself reruns a task whose worker or node was lost (max_retries); a `metaprl` process
    # that died under a living worker comes back here as its exit status.
    task = ray.remote(num_cpus=1, max_retries=retries)(run_task)
    attempts = dict.fromkeys(ids, 1)
    pending = {task.remote(command, args, out, i): i for i in ids}
    failed: dict[str, str] = {}
    finished = 0
    while pending:
        [ref], _ = ray.wait(list(pending), num_returns=1)
        run_id = pending.pop(ref)
        try:
            code, message = ray.get(ref)
        except ray.exceptions.RayError as e:  # its worker or node lost more often than Ray retries
            code, message = None, f"its Ray task failed: {e}"
        if code == 0:
            finished += 1
            log(f"[{finished}/{len(ids)}] {run_id} finished")
        elif code in (None, _USER_ERROR) or attempts[run_id] > retries:
            failed[run_id] = message
            log(f"{run_id} failed after {attempts[run_id]} attempt(s): {message}")
        else:
            attempts[run_id] += 1
            log(f"{run_id} {_exit_reason(code)}; attempt {attempts[run_id]} of {retries + 1} continues it")
            pending[task.remote(command, args, out, run_id)] = run_id
    return failed


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _check_reproduce_args(args: Sequence[str]) -> None:
    for arg in args:
        if arg.split("=", 1)[0] in _DRIVER_FLAGS:
            raise SweepError(
                f"{arg}: the driver passes {', '.join(_DRIVER_FLAGS)} to `metaprl reproduce` itself "
                "(give --out and --plan-only to the driver, before --)"
            )


def sweep(
    args: Sequence[str], out: str, command: Sequence[str] | str | None = None, address: str | None = None,
    num_cpus: int | None = None, retries: int = 3, log: Callable[[str], None] = _stderr,
) -> dict[str, Any]:
    """Join Ray, plan, run every run as a Ray task (retrying died ones), collect. Returns the run
    ids, the seconds taken and the collect line; raises `SweepError` for what stopped it.
    `command` is the `metaprl` to run (a path, or an argv prefix); None: each node's own."""
    _check_reproduce_args(args)
    if retries < 0:
        raise SweepError(f"--retries must be at least 0, got {retries}")
    if isinstance(command, str):
        command = [command]
    local = cli.command() if command is None else list(command)
    start = time.monotonic()
    ray = _connect(address, num_cpus)
    try:
        ids = plan(local, args, out)
        log(f"{len(ids)} runs on Ray ({ray.cluster_resources().get('CPU', 0):.0f} CPUs) into {out}")
        failed = _run_all(ray, ids, command, args, out, retries, log)
    finally:
        ray.shutdown()
    if failed:
        details = "\n".join(f"{run_id}: {message}" for run_id, message in failed.items())
        raise SweepError(f"{len(failed)} of {len(ids)} runs failed (the others are kept in {out}):\n{details}")
    summary = _checked(reproduce(local, args, out, "--collect")).strip()
    return {"runs": ids, "seconds": time.monotonic() - start, "collect": summary}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m metaprl.sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--address", help="the Ray cluster to join, e.g. ray://head:10001 (default: start a local one)")
    parser.add_argument("--num-cpus", type=int, help="CPUs of a local Ray instance (default: all)")
    parser.add_argument("--out", required=True, help="the output directory, the same shared path on every node")
    parser.add_argument("--metaprl", help="the metaprl executable on every node (default: each node's installed package)")
    parser.add_argument("--retries", type=int, default=3,
                        help="runs of a run whose process died, after its first (default: 3)")
    parser.add_argument("--plan-only", action="store_true",
                        help="write OUT/plan.json and list the run ids, one per line (no Ray)")
    parser.add_argument("reproduce_args", nargs=argparse.REMAINDER,
                        help="arguments of `metaprl reproduce` (after --)")
    ns = parser.parse_args(argv)
    rest = ns.reproduce_args[1:] if ns.reproduce_args[:1] == ["--"] else ns.reproduce_args
    try:
        if ns.plan_only:
            _check_reproduce_args(rest)
            print("\n".join(plan(cli.command() if ns.metaprl is None else [ns.metaprl], rest, ns.out)))
            return 0
        result = sweep(rest, ns.out, ns.metaprl, ns.address, ns.num_cpus, ns.retries)
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Ctrl-C reaches the runs too: each saves its checkpoint and the next sweep continues it.
        print(f"interrupted: finished runs are kept in {ns.out}; run the same command again to resume",
              file=sys.stderr)
        return 128 + signal.SIGINT
    print(f"{len(result['runs'])} runs in {result['seconds']:.0f} s; {result['collect']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
