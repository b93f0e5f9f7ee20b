"""Evaluation (paper section 6 and ../shared/METRICS.md): the quality figures, the baselines they
are compared with, and the evaluation runs.
"""
