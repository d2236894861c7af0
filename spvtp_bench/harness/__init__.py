"""The model-agnostic harness: Predictor protocol, prompt variants and interventions, runner, conformance."""

from .api import Predictor, PredictorContext, SampleBatch

__all__ = ["Predictor", "PredictorContext", "SampleBatch"]
