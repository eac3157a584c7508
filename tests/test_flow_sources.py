"""The evaluations' flow sources refuse settings they cannot serve, with the option to fix."""

from __future__ import annotations

import argparse

import pytest

from ecflow_opt.errors import InvalidInputError
from ecflow_opt.eval.flow_sources import FLOW_SOURCES, add_flow_arguments, checkpoint_sha256, predictor


def test_a_model_flow_needs_a_checkpoint_and_a_nearest_flow_its_demos():
    with pytest.raises(InvalidInputError, match="--checkpoint"):
        predictor({"flow": "model", "checkpoint": None, "ddim_steps": 5})
    with pytest.raises(InvalidInputError, match="--train-data"):
        predictor({"flow": "nearest", "train_data": None, "horizon": 8})
    with pytest.raises(InvalidInputError, match="flow must be one of"):
        predictor({"flow": "magic"})
    assert checkpoint_sha256({"flow": "oracle"}) is None


def test_both_suites_take_the_same_flow_options():
    from ecflow_opt.eval.metaworld import build_parser as metaworld_parser
    from ecflow_opt.eval.robosuite import build_parser as robosuite_parser

    reference = argparse.ArgumentParser()
    add_flow_arguments(reference)
    args = ["--flow", "nearest", "--train-data", "d", "--ddim-steps", "3", "--samples", "2"]
    want = vars(reference.parse_args(args))
    for parser in (metaworld_parser(), robosuite_parser()):
        got = vars(parser.parse_args(args))
        assert {k: got[k] for k in want} == want
    assert set(FLOW_SOURCES) == {"oracle", "model", "nearest"}
