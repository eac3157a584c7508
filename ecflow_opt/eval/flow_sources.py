"""Where an evaluation's flows come from, for every suite: the oracle, a trained model, or the nearest demo.

``flow_source(settings, scene, seed)`` gives the executor's callable ``source(scene) -> Flow``; the settings name
``flow`` (one of :data:`FLOW_SOURCES`), ``horizon``, ``points`` and, as the flow needs them, ``sampling``,
``checkpoint``, ``ddim_steps``, ``samples``, ``select`` and ``train_data``. A predictor loads once per worker process.
"""

from __future__ import annotations

import argparse

from ..errors import InvalidInputError
from ..sim.predicted_flow import SELECT

FLOW_SOURCES = ("oracle", "model", "nearest")
_PREDICTORS: dict[tuple, object] = {}  # per worker process: a model loads once, not per episode


def flow_source(settings: dict, scene, seed: int):
    """The flow source of one episode (the oracle keeps a private twin of ``scene``: close it with the scene)."""
    spread = settings.get("sampling", "links")
    if settings["flow"] == "oracle":
        from ..sim.oracle import OracleFlow

        return OracleFlow(scene, horizon=settings["horizon"], n_points=settings["points"], seed=seed, spread=spread)
    from ..sim.predicted_flow import PredictedFlow

    return PredictedFlow(predictor(settings), n_points=settings["points"], spread=spread, seed=seed,
                         samples=settings.get("samples", 1), select=settings.get("select", "mean"))


def predictor(settings: dict):
    """The model (``--flow model``) or the nearest-demo baseline (``--flow nearest``) of these settings."""
    key = (settings["flow"], settings.get("checkpoint"), settings.get("train_data"), settings.get("ddim_steps"))
    if key not in _PREDICTORS:
        if settings["flow"] == "model":
            if not settings.get("checkpoint"):
                raise InvalidInputError("--flow model needs --checkpoint PATH (a model.pt from `ecflow train`)")
            import torch

            from ..learn.predictor import FlowPredictor

            torch.set_num_threads(1)  # the workers are the parallelism: more threads only contend for the cores
            _PREDICTORS[key] = FlowPredictor.from_checkpoint(settings["checkpoint"], steps=settings["ddim_steps"])
        elif settings["flow"] == "nearest":
            if not settings.get("train_data"):
                raise InvalidInputError("--flow nearest needs --train-data DATASET (the demos to copy from)")
            from ..learn.nearest import NearestDemoFlow

            _PREDICTORS[key] = NearestDemoFlow(settings["train_data"], settings["horizon"])
        else:
            raise InvalidInputError(f"flow must be one of {FLOW_SOURCES}, got {settings['flow']!r}")
    return _PREDICTORS[key]


def checkpoint_sha256(settings: dict) -> str | None:
    """The SHA-256 of a model flow's checkpoint (None for the other sources)."""
    return predictor(settings).sha256 if settings["flow"] == "model" else None


def add_flow_arguments(p: argparse.ArgumentParser) -> None:
    """``--flow``, ``--checkpoint``, ``--train-data``, ``--ddim-steps``, ``--samples``, ``--select``."""
    p.add_argument("--flow", choices=FLOW_SOURCES, default="oracle")
    p.add_argument("--checkpoint", help="--flow model: a model.pt from `ecflow train`")
    p.add_argument("--train-data", dest="train_data", help="--flow nearest: the training dataset to copy from")
    p.add_argument("--ddim-steps", dest="ddim_steps", type=int, default=5, help="--flow model: DDIM steps")
    p.add_argument("--samples", type=int, default=1, help="--flow model: draw this many flows per plan")
    p.add_argument("--select", choices=SELECT, default="mean",
                   help="--samples > 1: plan on the draws' mean, or on the draw whose plan has the lowest residual")


def check_flow_arguments(args: argparse.Namespace) -> None:
    """Refuse ``--samples`` and ``--select`` where the flow source cannot honour them."""
    if args.samples < 1 or (args.samples > 1 and args.flow != "model"):
        raise InvalidInputError("--samples must be >= 1, and above 1 only with --flow model")
    if args.select != "mean" and args.samples < 2:
        raise InvalidInputError(f"--select {args.select} chooses among sampled flows: it needs --samples >= 2")
