"""synth: guaranteed strategies for bouncing robots, from boundary visibility.

The pipeline, one module a stage: environment -> partition -> graph -> queries
(navigate, patrol, funnel/localize) -> validation (simulate, certify) -> report.

The names below are the public API; the heavier stages (cvxpy, CasADi, matplotlib) are
imported on first use, so ``import synth`` stays fast.

Examples
--------
>>> import synth
>>> G = synth.bounce_graph(synth.load_environment("two_rooms"))
>>> plan = synth.plan_navigation(G, 0, 16, objective="widest")
>>> plan.path, round(plan.required_accuracy, 4)
((0, 18, 9, 16), 0.0622)
"""

from __future__ import annotations

import importlib

from synth.environment import Environment
from synth.errors import (
    InvalidEnvironmentError,
    InvalidQueryError,
    ModelFileError,
    SynthError,
)
from synth.model_files import (
    default_environment,
    environment_from_dict,
    load_environment,
    model_names,
)

__version__ = "0.1.0"

#: Public name -> module that defines it (imported lazily by __getattr__).
_LAZY = {
    "partition": "synth.partitioning", "Partition": "synth.partitioning",
    "bounce_graph": "synth.graph", "safe_graph": "synth.graph",
    "safe_intervals": "synth.safety", "graph_stats": "synth.graph",
    "beam_is_safe": "synth.transition", "landing_interval": "synth.transition",
    "contraction": "synth.transition",
    "Rule": "synth.rules", "rollout": "synth.simulate", "run_schedule": "synth.simulate",
    "plan_navigation": "synth.navigate", "BoundarySet": "synth.sets",
    "Plan": "synth.plan", "load_plan": "synth.plan",
    "certify_plan": "synth.certify", "simulate_plan": "synth.certify",
    "plan_patrol": "synth.patrol", "PatrolQuery": "synth.patrol",
    "plan_rule_navigation": "synth.rule_plans", "plan_rule_patrol": "synth.rule_plans",
    "run_rule_schedule": "synth.simulate",
    "lemma3_range": "synth.cycles", "theorem1_fixed_point": "synth.cycles",
    "random_star": "synth.generate", "rooms_and_corridors": "synth.generate",
    "worst_case": "synth.generate",
    "graph_report": "synth.report",
    "ray_shoot": "synth.raycast", "orient": "synth.geometry",
    "certified_arcs": "synth.safety",
    "plan_funnel": "synth.funnel", "tracked_reach": "synth.reach",
    "propagate_sets": "synth.safety", "propagate_path": "synth.reach",
    "localize": "synth.localization", "laps_to_epsilon": "synth.cycles",
    "plot_environment": "synth.plot", "plot_trajectory": "synth.plot",
    "plot_rollouts": "synth.plot", "plot_safe_graph": "synth.plot",
    "plot_patrol": "synth.plot", "save_figure": "synth.plot",
}

__all__ = [
    "Environment", "default_environment", "environment_from_dict", "load_environment",
    "model_names", "SynthError", "InvalidEnvironmentError", "InvalidQueryError",
    "ModelFileError", *_LAZY,
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'synth' has no attribute {name!r}")
