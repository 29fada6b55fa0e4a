"""Control: the paper's adaptive admittance along the surface normal, the beat's
strike-to-strike corrections (the project's depth, the paper's eq. 4 turn), differential
IK for the offset, and the protective stop (the safety limits, plan check and watchdog are
:mod:`massage_opt.safety`, the stage below)."""

from massage_opt.control.admittance import (
    AdaptiveAdmittance,
    AdmittanceState,
    characteristic_roots,
    stability_margin,
)
from massage_opt.control.correction import (
    CORRECTIONS,
    BeatCorrection,
    CycleLearning,
    PaperEq4Correction,
    StrikeCorrection,
    StrikeRecord,
)
from massage_opt.control.diffik import OffsetIK
from massage_opt.control.stop import ProtectiveStop, retract_configuration

__all__ = [
    "CORRECTIONS",
    "AdaptiveAdmittance",
    "AdmittanceState",
    "BeatCorrection",
    "CycleLearning",
    "OffsetIK",
    "PaperEq4Correction",
    "ProtectiveStop",
    "StrikeCorrection",
    "StrikeRecord",
    "characteristic_roots",
    "retract_configuration",
    "stability_margin",
]
