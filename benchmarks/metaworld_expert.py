"""Success of Meta-World's scripted experts on our seeded layouts: the ceiling of any oracle-flow result.

    python benchmarks/metaworld_expert.py --tasks paper --seeds 0-24      # prints JSON
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from ecflow_opt.eval.selection import parse_seeds, parse_tasks
from ecflow_opt.sim.metaworld_env import expert
from ecflow_opt.sim.scene import Scene


def expert_success(task: str, seed: int, max_steps: int = 500) -> bool:
    with Scene(task, seed) as scene:
        policy = expert(scene.task.policy_class)
        while scene.steps < max_steps:
            success, _ = scene.step(policy.get_action(scene.expert_observation()))
            if success:
                return True
    return False


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default="paper")
    p.add_argument("--seeds", default="0-24")
    args = p.parse_args()
    out = {}
    for task in parse_tasks(args.tasks):
        ok = {seed: expert_success(task, seed) for seed in parse_seeds(args.seeds)}
        out[task] = {"success": float(np.mean(list(ok.values()))), "failed_seeds": [s for s, v in ok.items() if not v]}
    out["average"] = float(np.mean([v["success"] for v in out.values()]))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
