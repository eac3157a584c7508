"""Evaluation on benchmarks (Meta-World: ``python -m ecflow_opt.eval.metaworld``)."""
