"""Metrics of the paper as pure, vectorized numpy functions."""

from .core import METRIC_KEYS, Thresholds, aggregate, per_sample_errors, per_sample_values, summarize

__all__ = ["METRIC_KEYS", "Thresholds", "aggregate", "per_sample_errors", "per_sample_values", "summarize"]
