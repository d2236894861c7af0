"""Post-hoc phase analysis from the ground truth: the five-phase segmenter, the pick/place contact detector,
per-phase / pick-place / horizon scoring (paper Section 5 and its appendix).

``segment_five_phase`` and ``detect_pick_place`` are pure functions of one episode's strided signals (their
``*_batch`` forms give the same results for many episodes at once, vectorised over episodes); ``segment_bundle``
runs both on a ground-truth bundle once; ``phase_report`` groups a score's per-sample values and per-step errors
by the labels.
"""

from .five_phase import (
    FIVE_PHASE_VERSION,
    PHASES,
    FivePhaseParams,
    FivePhaseResult,
    segment_five_phase,
    segment_five_phase_batch,
)
from .pick_place import PICK_PLACE_VERSION, PickPlaceParams, PickPlaceResult, detect_pick_place, detect_pick_place_batch
from .segmentation import BundleSegmentation, SampleLabels, segment_bundle

__all__ = [
    "FIVE_PHASE_VERSION", "PHASES", "PICK_PLACE_VERSION", "BundleSegmentation", "FivePhaseParams", "FivePhaseResult",
    "PickPlaceParams", "PickPlaceResult", "SampleLabels", "detect_pick_place", "detect_pick_place_batch",
    "segment_bundle", "segment_five_phase", "segment_five_phase_batch",
]
