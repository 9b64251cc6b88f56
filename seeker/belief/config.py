"""Configuration of the signal-belief models (paper defaults), composable by the scenario schema."""

from __future__ import annotations

from enum import StrEnum
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class ModelName(StrEnum):
    """The signal belief models ``seeker.belief.make_model`` builds by name."""

    fg = "fg"  # the paper's factor graph (global chain + local grid)
    gp = "gp"  # Gaussian process on every measurement
    gp_limited = "gp_limited"  # Gaussian process on the limit_k measurements nearest the robot


class FactorGraphConfig(BaseModel):
    """The paper's global (iSAM2 chain) + local (roadmap) factor-graph signal belief."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    meas_var: float = Field(0.01, gt=0, description="sigma^2_meas of a measurement / hypothetical unary factor [model units^2]")
    alpha_dist: float = Field(0.1, gt=0, description="alpha_dist in sigma^2_dist = eps + alpha_dist * distance [model units^2 / m]")
    eps_var: float = Field(1e-3, gt=0, description="eps in sigma^2_dist = eps + alpha_dist * distance [model units^2]")
    alpha_occ: float = Field(0.5, ge=0, description="alpha_occ in sigma^2_occ(i) = alpha_occ * p_occ(i) [model units^2]")
    d_min_m: float = Field(0.25, ge=0, description="a new global node only after moving more than this from the last node [m]")
    k_global: int = Field(200, ge=1, description="k_g: global nodes nearest the robot that feed the local graph (paper robot profile: 100)")
    prior_mean: float = Field(0.5, description="weak prior mean on the first global value and on every local / query value [model units]")
    prior_var: float = Field(1.0, gt=0, description="weak prior variance matching prior_mean [model units^2]")
    local_prior_var: float = Field(10.0, gt=0, description="weak prior N(prior_mean, local_prior_var) on local values (which: local_prior), so values cut off from data keep a finite, large variance; weaker than prior_var because the many per-node priors of a 2-D lattice act together [model units^2]")
    local_prior: Literal["every_cell", "unanchored"] = Field("unanchored", description="which local values get the weak local prior: only those of a linked part with no global factor (the paper's Algorithm 2, which has no local prior), or every cell; every_cell pulls unmeasured cells (unknown space, beyond walls, outside the building) towards prior_mean, and the measured region with them")
    local_subsample: int = Field(1, ge=1, le=4, description="keep every k-th grid row/column in the local graph (2 = the paper's field trial); needs LocalRoadmap.shape")
    local_snap_m: float = Field(1.0, gt=0, description="a query within this distance of a local node is answered by the local graph, else by the global graph [m]")
    query_k_global: int = Field(4, ge=1, description="a query answered by the global graph is linked to this many nearest global nodes")
    cache_size: int = Field(4096, ge=1, description="LRU size of the hypothetical-set cache (entries)")
    hypothetical_variance: Literal["prior", "measurement"] = Field("prior", description="variance of a hypothetical measurement's unary factor: the node's posterior variance before the hypotheticals (the paper's Algorithm 3) or meas_var")
    backend: Literal["native", "gtsam"] = Field("native", description="who solves: native (Kalman smoother for the global chain, banded block LDL^T + Woodbury for the local graph; no gtsam object at run time) or gtsam (ISAM2 global graph, GaussianFactorGraph elimination + marginals for the local graph); both give the same posterior")
    gtsam_flush_every: int = Field(64, ge=1, description="backend gtsam: new global factors are pushed into ISAM2 in batches of this many (and before every answer)")
    kdtree_tail: int = Field(64, ge=1, description="global nodes added since the last KD-tree build are searched brute force until there are this many, then the tree is rebuilt")


class GPConfig(BaseModel):
    """The paper's GP baselines: squared-exponential kernel, exact Cholesky inference."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    length_scale_m: float = Field(3.0, gt=0, description="squared-exponential length scale [m]")
    signal_var: float = Field(1.0, gt=0, description="kernel signal variance (same as the factor graph prior_var) [model units^2]")
    noise_var: float = Field(0.01, gt=0, description="observation noise of one measurement / hypothetical [model units^2]")
    d_min_m: float = Field(0.25, ge=0, description="a new training point only after moving more than this from the last one [m]")
    d_min_rule: Literal["drop", "average"] = Field("drop", description="a measurement within d_min_m of the last training point: dropped (the paper) or averaged into it (noise_var / count, as the factor graph stacks unary factors)")
    prior_mean: float = Field(0.5, description="constant prior mean (same as the factor graph) [model units]")
    limit_k: int | None = Field(None, ge=1, description="None: full GP; k: inference uses only the k training points nearest the robot position (set_local_roadmap's robot_m, else the last measurement; GP limited; make_model('gp_limited') sets 200)")
