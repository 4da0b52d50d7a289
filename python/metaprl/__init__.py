"""metaprl from Python: Hanoi, Stacking and Hiking as Gymnasium environments (Rust inside),
a native vector env, the exact solvers, and metaprl's trained policies and programs.

Importing the package registers ``metaprl/Hanoi-v0`` (``discs=``, ``goal=``),
``metaprl/Stacking-v0`` (``plates=``, ``layout=``) and ``metaprl/Hiking-v0`` (``stars=``,
``layout=``); ``layout=None``/``goal=None`` mean the family's default.

>>> import gymnasium as gym, metaprl
>>> env = gym.make("metaprl/Hanoi-v0", discs=3)
>>> obs, info = env.reset(seed=0)
>>> info["optimal_steps"]
7
"""

from metaprl import spec
from metaprl.envs import HanoiEnv, HikingEnv, MetaprlEnv, StackingEnv
from metaprl.policy import Policy, load_policy
from metaprl.registration import ENV_IDS, register_envs
from metaprl.solve import Plan, solve
from metaprl.vector import HanoiVectorEnv, HikingVectorEnv, MetaprlVectorEnv, StackingVectorEnv

register_envs()

__all__ = [
    "ENV_IDS",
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
    "load_policy",
    "register_envs",
    "solve",
    "spec",
]
