"""metaprl from Python: Hanoi, Stacking and Hiking as Gymnasium environments (Rust inside),
a native vector env, the exact solvers, metaprl's trained policies and programs, and the
``metaprl`` command line itself (:mod:`metaprl.cli`; the Ray sweep driver is :mod:`metaprl.sweep`).

Importing the package registers ``metaprl/Hanoi-v0`` (``discs=``, ``goal=``),
``metaprl/Stacking-v0`` (``plates=``, ``layout=``) and ``metaprl/Hiking-v0`` (``stars=``,
``layout=``); ``layout=None``/``goal=None`` mean the family's default.

>>> import gymnasium as gym, metaprl
>>> env = gym.make("metaprl/Hanoi-v0", discs=3)
>>> obs, info = env.reset(seed=0)
>>> info["optimal_steps"]
7
"""

from metaprl import _native, spec
from metaprl.envs import HanoiEnv, HikingEnv, MetaprlEnv, StackingEnv
from metaprl.policy import Agent, Policy, load_policy
from metaprl.registration import ENV_IDS, register_envs
from metaprl.solve import Plan, solve
from metaprl.vector import HanoiVectorEnv, HikingVectorEnv, MetaprlVectorEnv, StackingVectorEnv

register_envs()

#: The package's version (the CLI's ``metaprl --version`` is the same).
__version__: str = _native.__version__

__all__ = [
    "ENV_IDS",
    "Agent",
    "HanoiEnv",
    "HanoiVectorEnv",
    "HikingEnv",
    "HikingVectorEnv",
    "MetaprlEnv",
    "MetaprlVectorEnv",
    "Plan",
    "Policy",
    "StackingEnv",
    "StackingVectorEnv",
    "__version__",
    "load_policy",
    "register_envs",
    "solve",
    "spec",
]
