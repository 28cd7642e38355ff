"""Real-time beam prediction: a streaming predictor that keeps its state across frames.

:class:`BeamPredictor` (:mod:`meshtwin.predict.predictor`) takes one :class:`Frame` at a time
(:mod:`meshtwin.predict.frames`: a dataset's rows in time order, or a live drop folder) and
returns a :class:`BeamPrediction`: the top-k L2 and L1 beams, their predicted powers, a
confidence margin, the UE position and the latency of each stage. ``meshtwin predict`` writes
one JSON line per frame.
"""

from meshtwin.predict.frames import Frame, dataset_frames, follow_frames
from meshtwin.predict.predictor import (
    PREDICT_MODES,
    STAGES,
    BeamPrediction,
    BeamPredictor,
    PredictError,
)

__all__ = [
    "PREDICT_MODES",
    "STAGES",
    "BeamPrediction",
    "BeamPredictor",
    "Frame",
    "PredictError",
    "dataset_frames",
    "follow_frames",
]
