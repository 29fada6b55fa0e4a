"""Control: the paper's adaptive admittance along the surface normal, the beat's
cycle-to-cycle correction, differential IK for the offset, and the safety layer."""

from .admittance import AdaptiveAdmittance, AdmittanceState, characteristic_roots
from .correction import BeatCorrection, CycleLearning, StrikeRecord
from .diffik import OffsetIK

__all__ = [
    "AdaptiveAdmittance",
    "AdmittanceState",
    "BeatCorrection",
    "CycleLearning",
    "OffsetIK",
    "StrikeRecord",
    "characteristic_roots",
]
