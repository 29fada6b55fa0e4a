"""massage_opt: planning and executing robotic massage.

The public API, re-exported here; see the README for a tour.
"""

from .errors import (
    ConfigurationError,
    FileFormatError,
    InfeasibleTechnique,
    InvalidInput,
    LimitViolation,
    MassageOptError,
    SafetyViolation,
    SolverFailure,
    UnknownFrame,
    UnknownName,
    UnknownTechnique,
    UnreachablePose,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "FileFormatError",
    "InfeasibleTechnique",
    "InvalidInput",
    "LimitViolation",
    "MassageOptError",
    "SafetyViolation",
    "SolverFailure",
    "UnknownFrame",
    "UnknownName",
    "UnknownTechnique",
    "UnreachablePose",
    "__version__",
]
