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
from seeker.belief.config import FactorGraphConfig, GPConfig, ModelName
from seeker.belief.factor_graph import FactorGraphModel
from seeker.belief.gp import GPModel


def make_model(name: ModelName | str, config: FactorGraphConfig | GPConfig | None = None, **params) -> SignalModel:
    """Build a signal belief by name ("fg" | "gp" | "gp_limited") from a config object or
    config fields as keyword arguments (unknown fields raise pydantic's ValidationError).
    "gp_limited" defaults ``limit_k`` to 200 (the paper's k_g)."""
    if name not in ModelName.__members__.values():
        raise ValueError(f"unknown signal model {name!r}; expected one of {', '.join(ModelName)}")
    if name == ModelName.fg:
        cfg = config if config is not None else FactorGraphConfig(**params)
        if not isinstance(cfg, FactorGraphConfig):
            raise TypeError(f"fg needs a FactorGraphConfig, got {type(cfg).__name__}")
        return FactorGraphModel(cfg)
    if config is None:  # gp or gp_limited
        if name == ModelName.gp_limited:
            params.setdefault("limit_k", 200)
        config = GPConfig(**params)
    if not isinstance(config, GPConfig):
        raise TypeError(f"{name} needs a GPConfig, got {type(config).__name__}")
    if (name == ModelName.gp) != (config.limit_k is None):
        raise ValueError(f"{name}: limit_k={config.limit_k} contradicts the model name")
    return GPModel(config)


__all__ = [
    "BeliefInputError",
    "FactorGraphConfig",
    "FactorGraphModel",
    "GPConfig",
    "GPModel",
    "LocalRoadmap",
    "ModelName",
    "ModelStats",
    "Prediction",
    "SignalModel",
    "SnrScale",
    "make_model",
]
