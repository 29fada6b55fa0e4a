"""massage_opt: planning and executing robotic massage.

The public API, re-exported here; see the README for a tour. Each name also lives in the
module that defines it (``massage_opt.kinematics.frame_pose``...).
"""

from .analysis import (
    DEFAULT_RULE,
    FEATURE_NAMES,
    Cell,
    Comparison,
    Features,
    FeatureWarning,
    Spectrum,
    ToleranceRule,
    compare,
    features,
    spectrum,
)
from .analysis.plots import (
    plot_recordings,
)
from .assembly import (
    mount_hand,
)
from .errors import (
    ConfigurationError,
    FileFormatError,
    ForceLimitExceeded,
    InfeasibleTechnique,
    InvalidInput,
    LimitViolation,
    MassageOptError,
    ProblemError,
    SafetyViolation,
    SolverFailure,
    SpeedLimitExceeded,
    UnknownFrame,
    UnknownName,
    UnknownTechnique,
    UnreachablePose,
)
from .kinematics import (
    CasadiKinematics,
    IKResult,
    TwinCheck,
    check_twin,
    frame_jacobian,
    frame_pose,
    solve_ik,
)
from .limits import (
    JointLimits,
)
from .recording import (
    Recording,
    TechniqueFit,
    fit_technique,
    load_recording,
    save_recording,
    synthesize_recording,
)
from .reference import (
    EXPERT,
    PAPER_ROBOT,
    FeatureRow,
)
from .robot import (
    KNOWN_ARMS,
    Robot,
    load_robot,
)
from .techniques import (
    TECHNIQUES,
    BeatProfile,
    ForceProfile,
    PressProfile,
    ProfileFit,
    PushProfile,
    VibrateProfile,
    fit_profile,
    fitted_profile,
    force_profile,
)

__version__ = "0.1.0"

__all__ = [
    "BeatProfile",
    "CasadiKinematics",
    "Cell",
    "Comparison",
    "ConfigurationError",
    "DEFAULT_RULE",
    "EXPERT",
    "FEATURE_NAMES",
    "FeatureRow",
    "FeatureWarning",
    "Features",
    "FileFormatError",
    "ForceLimitExceeded",
    "ForceProfile",
    "IKResult",
    "InfeasibleTechnique",
    "InvalidInput",
    "JointLimits",
    "KNOWN_ARMS",
    "LimitViolation",
    "MassageOptError",
    "PAPER_ROBOT",
    "PressProfile",
    "ProblemError",
    "ProfileFit",
    "PushProfile",
    "Recording",
    "Robot",
    "SafetyViolation",
    "SolverFailure",
    "Spectrum",
    "SpeedLimitExceeded",
    "TECHNIQUES",
    "TechniqueFit",
    "ToleranceRule",
    "TwinCheck",
    "UnknownFrame",
    "UnknownName",
    "UnknownTechnique",
    "UnreachablePose",
    "VibrateProfile",
    "__version__",
    "check_twin",
    "compare",
    "features",
    "fit_profile",
    "fit_technique",
    "fitted_profile",
    "force_profile",
    "frame_jacobian",
    "frame_pose",
    "load_recording",
    "load_robot",
    "mount_hand",
    "plot_recordings",
    "save_recording",
    "solve_ik",
    "spectrum",
    "synthesize_recording",
]
