"""The robosuite evaluation script: bad input, records with the joint-level fields, resume."""

from __future__ import annotations

import json

import pytest

from ecflow_opt.eval.robosuite import main, tracking_summary


def test_unknown_tasks_are_refused(tmp_path, capsys):
    assert main(["--tasks", "Juggle", "--out", str(tmp_path / "r.jsonl")]) == 2
    assert "unknown robosuite tasks" in capsys.readouterr().err


def test_task_names_are_taken_case_aside():
    from ecflow_opt.errors import InvalidInputError
    from ecflow_opt.eval.selection import parse_robosuite_tasks
    from ecflow_opt.sim.robosuite_env import robosuite_task_name

    assert parse_robosuite_tasks("lift, DOOR,PickPlaceCan") == ["Lift", "Door", "PickPlaceCan"]
    assert robosuite_task_name(" pickplacecan ") == "PickPlaceCan"
    with pytest.raises(InvalidInputError, match="Lift"):
        robosuite_task_name("lifts")


def test_tracking_summary_takes_the_worst_joint_per_episode():
    records = [{"tracking_rms_rad": [0.001, 0.003], "tracking_max_rad": [0.01, 0.002], "refused_commands": 1},
               {"tracking_rms_rad": [0.002, 0.001], "tracking_max_rad": [0.004, 0.003], "saturated_ticks": 7,
                "reflexes": 1, "state_violations": 3}]
    s = tracking_summary(records)
    assert s["median_rms_rad"] == pytest.approx(0.0025) and s["max_error_rad"] == 0.01
    assert s["refused_commands"] == 1 and s["saturated_ticks"] == 7
    assert s["reflexes"] == 1 and s["state_violations"] == 3


@pytest.mark.slow
def test_an_oracle_episode_is_recorded_once(tmp_path, capsys):
    pytest.importorskip("robosuite")
    out = tmp_path / "lift.jsonl"
    args = ["--tasks", "Lift", "--seeds", "4", "--out", str(out), "--json"]
    assert main(args) == 0
    (record,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert record["success"] and record["code_version"] and len(record["tracking_rms_rad"]) == 7
    assert record["refused_commands"] == 0 and record["seconds_simulated"] > 1.0
    capsys.readouterr()
    assert main(args) == 0  # resumes: nothing left to run
    assert len(out.read_text().splitlines()) == 1
    assert json.loads(capsys.readouterr().out)["average"] == 1.0


@pytest.mark.slow
def test_an_oracle_episode_succeeds_with_free_space_and_the_grasp_along_the_ray(tmp_path):
    """The expert's flow, true to the scene, passes through no surface the camera sees and grasps the cube it
    reaches along its ray: both options leave the episode a success, and the record carries them."""
    pytest.importorskip("robosuite")
    out = tmp_path / "lift.jsonl"
    assert main(["--tasks", "Lift", "--seeds", "4", "--free-space", "--grasp-ray", "--grasp-search-m", "0.06",
                 "--out", str(out), "--json"]) == 0
    (record,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert record["free_space"] and record["grasp_ray"] and record["success"]
    assert record["refused_commands"] == 0


def test_every_executor_option_of_the_command_line_reaches_the_records():
    """An option the command line takes for the joint executor is one of the recorded settings (the executor's
    config is built from those settings by name: an unrecorded option would silently not run)."""
    from dataclasses import fields

    from ecflow_opt.eval.results import ROBOSUITE_SETTINGS
    from ecflow_opt.eval.robosuite import build_parser
    from ecflow_opt.sim.joint_executor import JointExecutorConfig

    options = {a.dest for a in build_parser()._actions}
    executor = {f.name for f in fields(JointExecutorConfig)} & options
    assert "hold_stiffness" in executor and executor <= set(ROBOSUITE_SETTINGS)
