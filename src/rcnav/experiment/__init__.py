"""Experiments: configuration, training stages, evaluation, ablations, reports, figures."""
