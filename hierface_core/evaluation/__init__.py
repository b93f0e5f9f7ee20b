"""Evaluation: the quality figures and baselines of METRICS.md, and the evaluation runs."""
