"""Constructing seeded Meta-World environments and their scripted experts (needs the ``sim`` extra)."""

from __future__ import annotations

from ..errors import MissingDependencyError
from ..optional import require_mujoco


def metaworld_envs() -> dict:
    """Meta-World 3's goal-observable environment classes keyed by ``"<task>-v3"``."""
    require_mujoco()
    try:
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE
    except ImportError as exc:
        raise MissingDependencyError("metaworld", "sim") from exc
    suffix = "-goal-observable"
    return {name[: -len(suffix)]: cls for name, cls in ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE.items()}


def make_env(env_name: str, seed: int):
    """A reset Meta-World env whose object and goal positions are fixed by ``seed`` (same seed, same layout).

    The step limit is Meta-World's 500; callers that run past it (the oracle's private copy) raise it.
    """
    env = metaworld_envs()[env_name](seed=int(seed))
    env.reset()
    return env


def expert(policy_class: str):
    """An instance of the scripted expert ``metaworld.policies.<policy_class>``."""
    import metaworld.policies as policies

    return getattr(policies, policy_class)()
