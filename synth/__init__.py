"""synth: guaranteed strategies for bouncing robots, from boundary visibility.

The pipeline, one module a stage: environment -> partition -> graph -> queries
(navigate, patrol, localize) -> validation (simulate, certify) -> report.
"""

from synth.environment import (
    Environment,
    default_environment,
    environment_from_dict,
    load_environment,
    model_names,
)
from synth.errors import (
    InvalidEnvironmentError,
    InvalidQueryError,
    ModelFileError,
    SynthError,
)

__all__ = [
    "Environment",
    "default_environment",
    "environment_from_dict",
    "load_environment",
    "model_names",
    "SynthError",
    "InvalidEnvironmentError",
    "InvalidQueryError",
    "ModelFileError",
]

__version__ = "0.1.0"
