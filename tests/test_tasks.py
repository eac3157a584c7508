"""Meta-World task table: instructions, push-or-grasp, experts, the paper's published rows."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("metaworld")

import metaworld.policies  # noqa: E402

from ecflow_opt.errors import InvalidInputError  # noqa: E402
from ecflow_opt.sim.tasks import PAPER_RESULTS, PAPER_TASKS, all_tasks, task_info  # noqa: E402


def test_every_task_has_an_expert_and_an_instruction():
    names = all_tasks()
    assert len(names) == 50 and set(PAPER_TASKS) <= set(names)
    for name in names:
        info = task_info(name)
        assert info.instruction and info.strategy in ("push", "grasp")
        assert hasattr(metaworld.policies, info.policy_class), info.policy_class


def test_paper_rules_and_rows():
    assert task_info("hammer").strategy == "grasp" and task_info("hammer").grasp_bodies == ("hammer",)
    assert task_info("door-open-v3").strategy == "push"
    for name, row in PAPER_RESULTS.items():
        assert len(row) == len(PAPER_TASKS) + 1
        assert abs(np.mean(row[:-1]) - row[-1]) < 0.006, name  # the published average is the mean
    with pytest.raises(InvalidInputError):
        task_info("open-the-pod-bay-doors")
