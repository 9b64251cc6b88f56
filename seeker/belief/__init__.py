"""Signal belief models: the paper's factor graph and its GP baselines, behind ``SignalModel``."""

from __future__ import annotations

from seeker.belief.base import (
    BeliefInputError,
    LocalRoadmap,
    ModelStats,
    Prediction,
    SignalModel,
    SnrScale,
)
from seeker.belief.config import FactorGraphConfig, GPConfig
from seeker.belief.factor_graph import FactorGraphModel
from seeker.belief.gp import GPModel

MODEL_NAMES = ("fg", "gp", "gp_limited")


def make_model(name: str, config: FactorGraphConfig | GPConfig | None = None, **params) -> SignalModel:
    """Build a signal belief by name ("fg" | "gp" | "gp_limited") from a config object or
    config fields as keyword arguments (unknown fields raise pydantic's ValidationError).
    "gp_limited" defaults ``limit_k`` to 200 (the paper's k_g)."""
    if name == "fg":
        cfg = config if config is not None else FactorGraphConfig(**params)
        if not isinstance(cfg, FactorGraphConfig):
            raise TypeError(f"fg needs a FactorGraphConfig, got {type(cfg).__name__}")
        return FactorGraphModel(cfg)
    if name in ("gp", "gp_limited"):
        if config is None:
            if name == "gp_limited":
                params.setdefault("limit_k", 200)
            config = GPConfig(**params)
        if not isinstance(config, GPConfig):
            raise TypeError(f"{name} needs a GPConfig, got {type(config).__name__}")
        if (name == "gp") != (config.limit_k is None):
            raise ValueError(f"{name}: limit_k={config.limit_k} contradicts the model name")
        return GPModel(config)
    raise ValueError(f"unknown signal model {name!r}; expected one of {MODEL_NAMES}")


__all__ = [
    "BeliefInputError",
    "FactorGraphConfig",
    "FactorGraphModel",
    "GPConfig",
    "GPModel",
    "LocalRoadmap",
    "MODEL_NAMES",
    "ModelStats",
    "Prediction",
    "SignalModel",
    "SnrScale",
    "make_model",
]
