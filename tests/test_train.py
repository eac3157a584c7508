"""Training: a tiny model overfits two episodes; an interrupted run resumes on the same loss curve."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import tiny_config  # noqa: E402

from ecflow_opt.errors import InvalidInputError  # noqa: E402
from ecflow_opt.learn.checkpoint import file_sha256  # noqa: E402
from ecflow_opt.learn.predictor import FlowPredictor  # noqa: E402
from ecflow_opt.learn.train import read_log, train  # noqa: E402


@pytest.mark.slow
def test_a_tiny_model_overfits_two_episodes(tiny_model, toy_flow_dataset):
    path, out = tiny_model
    log = read_log(out / "loss.csv")
    assert log[-1]["step"] == 300 and log[-1]["loss"] < log[0]["loss"] / 4
    assert (out / "loss.png").stat().st_size > 1000 and not list(out.glob("*.tmp*"))
    pred = FlowPredictor.from_checkpoint(path)
    for name in ("right", "down"):
        ep = toy_flow_dataset.load(name)
        frames = np.round(np.linspace(0, ep.n_frames - 1, 5)).astype(int)
        truth = ep.tracks[:, frames, :2]
        flow = pred.predict(ep.frames[0], ep.instruction, truth[:, 0], steps=20)
        err = np.linalg.norm(flow.uv[:, 1:] - truth[:, 1:], axis=-1).mean()
        zero = np.linalg.norm(truth[:, :1] - truth[:, 1:], axis=-1).mean()  # the zero-motion baseline
        assert err < 0.25 * zero, (name, err, zero)


@pytest.mark.slow
def test_resume_continues_the_same_loss_curve(toy_flow_dataset, tmp_path):
    cfg = tiny_config(steps=40)
    train(toy_flow_dataset.path, cfg, tmp_path / "straight", progress=False)
    train(toy_flow_dataset.path, cfg, tmp_path / "resumed", steps=30, progress=False)  # "interrupted" after 30
    rows = read_log(tmp_path / "resumed" / "loss.csv")
    assert rows[-1]["step"] == 30
    train(toy_flow_dataset.path, cfg, tmp_path / "resumed", progress=False)
    a, b = read_log(tmp_path / "straight" / "loss.csv"), read_log(tmp_path / "resumed" / "loss.csv")
    assert [r["step"] for r in a] == [r["step"] for r in b] == list(range(10, 41, 10))
    for key in ("loss", "flow", "image"):
        np.testing.assert_allclose([r[key] for r in b], [r[key] for r in a], rtol=1e-4)
    sa = torch.load(tmp_path / "straight" / "model.pt", weights_only=True)["state_dict"]
    sb = torch.load(tmp_path / "resumed" / "model.pt", weights_only=True)["state_dict"]
    for k in sa:
        torch.testing.assert_close(sa[k], sb[k], rtol=1e-4, atol=1e-6)


def test_resume_refuses_another_config(toy_flow_dataset, tmp_path):
    train(toy_flow_dataset.path, tiny_config(steps=10), tmp_path, progress=False)
    with pytest.raises(InvalidInputError, match="another config"):
        train(toy_flow_dataset.path, tiny_config(steps=20), tmp_path, progress=False)


def test_the_goal_branch_can_be_switched_off(toy_flow_dataset, tmp_path):
    path = train(toy_flow_dataset.path, tiny_config(steps=10, goal_branch=False), tmp_path, progress=False)
    log = read_log(tmp_path / "loss.csv")
    assert all(r["image"] == 0 for r in log) and all(r["loss"] == r["flow"] for r in log)
    state = torch.load(path, weights_only=True)["state_dict"]
    assert not any(k.startswith("goal.") for k in state)


def test_the_cli_trains(toy_flow_dataset, tmp_path, capsys):
    import yaml

    from ecflow_opt.cli import main

    cfg = tiny_config(steps=5)
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(cfg.to_dict()))
    assert main(["train", "--data", str(toy_flow_dataset.path), "--config", str(tmp_path / "tiny.yaml")]) == 0
    assert (tmp_path / "tiny" / "model.pt").exists() and "model written to" in capsys.readouterr().out
    assert main(["train", "--data", str(tmp_path / "nothing"), "--config", str(tmp_path / "tiny.yaml")]) == 2


@pytest.mark.slow
def test_local_pretrained_image_weights(toy_flow_dataset, tiny_model, tmp_path):
    import dataclasses

    from ecflow_opt.learn.model import FlowModel

    state = torch.load(tiny_model[0], weights_only=True)["state_dict"]
    encoder = {k.removeprefix("encoder."): v for k, v in state.items() if k.startswith("encoder.")}
    torch.save(encoder, tmp_path / "encoder.pt")
    cfg = tiny_config(steps=1)
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, image_weights=str(tmp_path / "encoder.pt")),
                              train=dataclasses.replace(cfg.train, lr=1e-12, goal_lr=1e-12, warmup=1))
    path = train(toy_flow_dataset.path, cfg, tmp_path / "run", progress=False)
    model = FlowModel(cfg.model, 64)
    model.load_state_dict(torch.load(path, weights_only=True)["state_dict"])
    for k, v in encoder.items():  # one step at a negligible learning rate: still the given weights
        torch.testing.assert_close(model.encoder.state_dict()[k], v, atol=1e-6, rtol=1e-5)
    missing = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, image_weights=str(tmp_path / "no.pt")))
    with pytest.raises(InvalidInputError, match="image encoder checkpoint not found"):
        train(toy_flow_dataset.path, missing, tmp_path / "run2", progress=False)


@pytest.mark.slow
def test_a_run_can_start_from_a_release(tiny_model, toy_flow_dataset, tmp_path):
    path, out = tiny_model
    trained = read_log(out / "loss.csv")
    cfg = tiny_config(steps=20)
    warm = train(toy_flow_dataset.path, cfg, tmp_path / "warm", progress=False, init=path)
    cold = read_log(train(toy_flow_dataset.path, cfg, tmp_path / "cold", progress=False).parent / "loss.csv")
    first = read_log(tmp_path / "warm" / "loss.csv")[0]["loss"]
    assert first < cold[0]["loss"] / 2 and first < 2 * trained[-1]["loss"]
    facts = torch.load(warm, weights_only=True)["trained"]
    parent = {"path": str(path), "sha256": file_sha256(path), "steps": 300,
              "seconds": pytest.approx(facts["init"]["seconds"])}
    assert facts["steps"] == 20 and facts["init_chain"] == [parent] and facts["init"] == parent
    assert facts["episodes"] == toy_flow_dataset.names  # the dataset's episodes are named in the release
    again = train(toy_flow_dataset.path, tiny_config(steps=2), tmp_path / "again", progress=False, init=warm)
    chain = torch.load(again, weights_only=True)["trained"]["init_chain"]
    assert [c["sha256"] for c in chain] == [file_sha256(warm), file_sha256(path)]  # the whole lineage
    with pytest.raises(InvalidInputError, match="another model config"):
        train(toy_flow_dataset.path, tiny_config(steps=5, goal_branch=False), tmp_path / "other", progress=False,
              init=path)
    with pytest.raises(InvalidInputError, match="no flow model"):
        train(toy_flow_dataset.path, cfg, tmp_path / "none", progress=False, init=tmp_path / "missing.pt")


@pytest.mark.slow
def test_two_processes_follow_the_single_process_loss_curve(toy_flow_dataset, tmp_path):
    """DDP over 2 CPU processes (gloo), each on half of the same global batch of 8, against one process: the
    same logged losses (rtol 1e-4) and the same weights (each tensor within 0.1 % in norm): the same run
    up to float summation order."""
    cfg = tiny_config(steps=30)
    one = train(toy_flow_dataset.path, cfg, tmp_path / "one", progress=False, threads=1)
    two = train(toy_flow_dataset.path, cfg, tmp_path / "two", progress=False, threads=1, nproc=2)
    a, b = read_log(tmp_path / "one" / "loss.csv"), read_log(tmp_path / "two" / "loss.csv")
    assert [r["step"] for r in a] == [r["step"] for r in b] == [10, 20, 30]
    for key in ("loss", "flow", "image"):
        np.testing.assert_allclose([r[key] for r in b], [r[key] for r in a], rtol=1e-4)
    sa, sb = (torch.load(p, weights_only=True) for p in (one, two))
    assert sb["trained"]["processes"] == 2 and sa["trained"]["processes"] == 1
    for k, wa in sa["state_dict"].items():  # per tensor: Adam magnifies rounding in near-zero gradients
        assert torch.linalg.norm(sb["state_dict"][k] - wa) <= 1e-3 * torch.linalg.norm(wa) + 1e-6, k
    with pytest.raises(InvalidInputError, match="multiple of the 3 processes"):
        train(toy_flow_dataset.path, cfg, tmp_path / "three", progress=False, nproc=3)
