"""Jobs in worker processes: the local pool and Ray (a local instance bound to 127.0.0.1) give the same results;
an episode whose Ray worker is killed is retried and recorded exactly once."""

from __future__ import annotations

import importlib.util
import json
import math
import os
from pathlib import Path

import pytest

from ecflow_opt.errors import InvalidInputError
from ecflow_opt.eval.runner import run_episodes
from ecflow_opt.parallel import RAY_RETRIES, map_jobs


def test_the_local_executor_returns_every_job_once():
    for workers in (1, 2):
        got = dict(map_jobs(math.factorial, list(range(7)), workers=workers, fresh_every=2))
        assert got == {i: math.factorial(i) for i in range(7)}


def test_bad_executor_settings_are_refused():
    with pytest.raises(InvalidInputError, match="executor must be one of"):
        list(map_jobs(math.factorial, [1], executor="slurm"))
    with pytest.raises(InvalidInputError, match="needs --executor ray"):
        list(map_jobs(math.factorial, [1], ray_address="auto"))
    with pytest.raises(InvalidInputError, match="workers must be"):
        list(map_jobs(math.factorial, [1], workers=0))


@pytest.fixture(scope="module")
def ray_local():
    if importlib.util.find_spec("ray") is None:  # not imported here: start_ray must import it first
        pytest.skip("ray is not installed")
    from ecflow_opt.parallel import start_ray

    ray = start_ray(2, None)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_binds_to_localhost_and_matches_the_local_pool(ray_local):
    assert {n["NodeManagerAddress"] for n in ray_local.nodes()} == {"127.0.0.1"}
    jobs = list(range(9))  # a library function: test modules are not importable in Ray's workers
    via_ray = dict(map_jobs(math.factorial, jobs, workers=2, executor="ray"))
    assert via_ray == dict(map_jobs(math.factorial, jobs, workers=2))


@pytest.mark.slow
def test_a_killed_ray_worker_is_retried_and_its_episode_recorded_once(ray_local, tmp_path):
    def flaky(job):  # a closure: Ray ships it by value to its workers
        task, seed, settings, marker = job
        tries = int(Path(marker).read_text()) if Path(marker).exists() else 0
        if task == "always-dies" or (task == "dies-once" and tries == 0):
            Path(marker).write_text(str(tries + 1))
            os._exit(1)  # the worker process dies mid-episode
        return {"task": task, "seed": seed, **settings, "success": True}

    episodes = [("fine", 0), ("dies-once", 0), ("fine", 1), ("always-dies", 0)]
    markers = [str(tmp_path / f"marker{i}") for i in range(len(episodes))]
    out = tmp_path / "records.jsonl"
    run_episodes(out, {"flow": "test"}, episodes, flaky, workers=2, extra=lambda i: markers[i], executor="ray")
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert sorted((r["task"], r["seed"]) for r in records) == sorted(episodes)  # each exactly once
    by_task = {(r["task"], r["seed"]): r for r in records}
    assert by_task[("dies-once", 0)]["success"] and by_task[("fine", 1)]["success"]
    lost = by_task[("always-dies", 0)]
    assert not lost["success"] and lost["status"].startswith(f"error: worker lost {RAY_RETRIES + 1} times")
    assert Path(markers[3]).read_text() == str(RAY_RETRIES + 1)  # tried once and retried twice
    # a rerun finds every episode recorded and runs none
    assert len(run_episodes(out, {"flow": "test"}, episodes, flaky, executor="ray")) == len(episodes)
