"""Shared fixtures: the `metaprl` CLI (the reference the bindings must agree with: the package's
own, or the executable `METAPRL_BIN` names) and the variants every test runs over."""

from __future__ import annotations

import json
import subprocess

import pytest

import metaprl._native as native
from metaprl.cli import command as cli_command

# Layouts (Stacking, Hiking) and goals (Hanoi) to test, as the crate names them; None is the
# family default. Every one must parse (REQUIRED); a name added here that the crate does not know
# yet would be skipped.
OPTIONS = {
    "hanoi": [None, "any", "b"],
    "stacking": [None, "fixed", "random", "route", "route-nested"],
    "hiking": [None, "fixed", "random", "trail", "trail-nested"],
}
REQUIRED = {family: set(options) for family, options in OPTIONS.items()}
# The Gymnasium id and keyword names of each family.
GYM = {
    "hanoi": ("metaprl/Hanoi-v0", "discs", "goal"),
    "stacking": ("metaprl/Stacking-v0", "plates", "layout"),
    "hiking": ("metaprl/Hiking-v0", "stars", "layout"),
}


def family_options():
    return [pytest.param(f, o, id=f"{f}-{o or 'default'}") for f, opts in OPTIONS.items() for o in opts]


def spec_or_skip(family: str, size: int, option: str | None) -> str:
    """The spec string, if the crate's parser takes it (else skip, unless it is required)."""
    text = f"{family}:{size}" + ("" if option is None else f":{option}")
    try:
        return native.Env(text).spec
    except ValueError as e:
        if option in REQUIRED[family]:
            raise
        pytest.skip(f"the crate does not know {text!r} yet: {e}")


def gym_kwargs(family: str, size: int, option: str | None) -> tuple[str, dict]:
    env_id, size_kw, option_kw = GYM[family]
    return env_id, {size_kw: size, option_kw: option}


@pytest.fixture(scope="session")
def metaprl_command() -> list[str]:
    """How to run the CLI: `METAPRL_BIN` if set, else the package's own (`python -m metaprl`)."""
    return cli_command()


@pytest.fixture(scope="session")
def cli(metaprl_command):
    """Run the CLI and return its stdout."""

    def run(*args: str) -> str:
        done = subprocess.run([*metaprl_command, *args], capture_output=True, text=True)
        assert done.returncode == 0, f"metaprl {' '.join(args)} failed:\n{done.stderr}"
        return done.stdout

    run.json = lambda *args: json.loads(run(*args, "--json"))
    return run
