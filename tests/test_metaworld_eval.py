"""The Meta-World evaluation script: seeds, resume, failures recorded, the paper's table."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("metaworld")

from ecflow_opt.errors import InvalidInputError  # noqa: E402
from ecflow_opt.eval import metaworld as ev  # noqa: E402
from ecflow_opt.eval.results import read_results  # noqa: E402
from ecflow_opt.eval.selection import parse_cameras, parse_seeds, parse_tasks  # noqa: E402
from ecflow_opt.sim.tasks import PAPER_RESULTS, PAPER_TASKS  # noqa: E402


def test_parse_seeds_and_tasks():
    assert parse_seeds("0-24") == list(range(25))
    assert parse_seeds("3, 0,5-7") == [0, 3, 5, 6, 7]
    for bad in ("", "a", "5-2"):
        with pytest.raises(InvalidInputError):
            parse_seeds(bad)
    assert parse_tasks("paper") == list(PAPER_TASKS)
    assert parse_tasks("door-open-v3,hammer") == ["door-open", "hammer"]
    with pytest.raises(InvalidInputError, match="unknown Meta-World task"):
        parse_tasks("door-open,fly")


def test_parse_cameras():
    assert parse_cameras("avdc") == ["corner", "corner2", "corner3"]
    assert parse_cameras("corner3, corner") == ["corner3", "corner"]
    for bad in ("", "corner,corner", "corner5", "corner,left"):
        with pytest.raises(InvalidInputError, match="cameras must be"):
            parse_cameras(bad)


@pytest.mark.slow
def test_several_cameras_run_each_episode_once_per_camera(tmp_path, capsys):
    """--camera corner,corner3: records per camera, resumed per camera, a table row per camera and one over all."""
    out = tmp_path / "r.jsonl"
    argv = ["--tasks", "button-press", "--seeds", "0", "--max-steps", "10", "--out", str(out)]
    assert ev.main([*argv, "--camera", "corner"]) == 0
    capsys.readouterr()
    assert ev.main([*argv, "--camera", "corner,corner3", "--json"]) == 0
    captured = capsys.readouterr()
    assert "1 already in" in captured.err and captured.err.count("running 1") == 1  # corner's episode is kept
    summary = json.loads(captured.out)
    assert set(summary["per_camera"]) == {"corner", "corner3"} and summary["episodes"] == 2
    assert sorted(r["camera"] for r in read_results(out)) == ["corner", "corner3"]
    assert ev.main([*argv, "--camera", "corner,corner3"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert [line.split()[4] for line in table[1:4]] == ["corner", "corner3", "all"]


@pytest.mark.slow
def test_resume_skips_finished_episodes(tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    argv = ["--tasks", "button-press", "--seeds", "0-1", "--max-steps", "10", "--out", str(out), "--json"]
    assert ev.main(argv) == 0
    first = read_results(out)
    assert len(first) == 2 and {r["seed"] for r in first} == {0, 1}
    assert all(not r["success"] and r["steps"] == 10 for r in first)  # 10 steps are too few
    with open(out, "a") as f:
        f.write('{"task": "button-press", "seed"')  # a torn line from an interrupted run
    capsys.readouterr()
    assert ev.main(argv) == 0
    err = capsys.readouterr().err
    assert "2 already in" in err and "running 0" in err
    assert len(read_results(out)) == 2
    # other settings are other episodes
    assert ev.main([*argv[:-1], "--mode", "eef", "--json"]) == 0
    assert len(read_results(out)) == 4
    assert ev.main([*argv[:-1], "--point-filter", "off", "--json"]) == 0
    records = read_results(out)
    assert len(records) == 6 and [r["point_filter"] for r in records[-2:]] == ["off", "off"]


def test_point_filter_off_reaches_the_solver():
    assert ev.solve_options({"point_filter": "on"}) == {}
    assert ev.solve_options({"point_filter": "off"})["point_filter"].enabled is False
    assert ev.solve_options({}) == {}  # records written before the setting existed ran with the filter


def test_an_exception_is_a_recorded_failure():
    settings = {k: v for k, v in vars(ev.build_parser().parse_args([])).items() if k in ev.SETTINGS}
    record = ev.run_episode(("door-open", 0, {**settings, "flow": "model"}, None))
    assert record["success"] is False and "error" in record and "needs --checkpoint" in record["status"]
    json.dumps(record)  # serialisable


@pytest.mark.slow
def test_learned_and_replayed_flows_run_end_to_end(tmp_path, capsys, tiny_model, handle_press_dataset):
    """--flow model (a tiny model: its flows are poor, the pipeline must still run) and --flow nearest."""
    out = tmp_path / "r.jsonl"
    base = ["--tasks", "handle-press", "--seeds", "0", "--max-steps", "40", "--out", str(out), "--json"]
    assert ev.main([*base, "--flow", "model", "--checkpoint", str(tiny_model[0]), "--ddim-steps", "3"]) == 0
    assert ev.main([*base, "--flow", "nearest", "--train-data", str(handle_press_dataset.path)]) == 0
    model, nearest = read_results(out)
    assert "error" not in model and model["checkpoint"] == str(tiny_model[0]) and model["ddim_steps"] == 3
    assert "error" not in nearest and nearest["plans"] >= 1 and nearest["solve_status"][0] == "solved"
    from ecflow_opt.learn.checkpoint import file_sha256
    from ecflow_opt.provenance import code_version

    assert model["checkpoint_sha256"] == file_sha256(tiny_model[0]) and nearest["checkpoint_sha256"] is None
    assert model["code_version"] == nearest["code_version"] == code_version()


def test_table_has_ours_beside_the_paper():
    records = [{"task": t, "seed": s, "success": (s % 2 == 0), "wall_s": 1.0} for t in PAPER_TASKS for s in range(4)]
    summary = ev.summarize(records, list(PAPER_TASKS))
    assert summary["average"] == pytest.approx(0.5) and summary["episodes"] == 36
    table = ev.format_table([("ours", summary)], list(PAPER_TASKS))
    lines = table.splitlines()
    assert lines[1].startswith("ours") and len(lines) == 2 + len(PAPER_RESULTS)
    assert "0.720" in table and "EC-Flow (paper)" in table
    np.testing.assert_allclose(float(lines[1].split()[1]), 0.5)
