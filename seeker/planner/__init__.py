"""Planners: hierarchical (local UCB receding horizon + global EI frontiers), baselines, path following."""

from seeker.planner.acquisition import expected_improvement, front_loading, ucb
from seeker.planner.base import Plan, PlanContext, PlannerConfig
from seeker.planner.follower import FollowerConfig, PathFollower, VelocityLimits
from seeker.planner.global_policy import plan_global
from seeker.planner.local import plan_local
from seeker.planner.orienteering import orienteer, sequence_value
from seeker.planner.planners import PLANNERS, Planner, PlannerName, make_planner, select_plan

__all__ = [
    "PLANNERS", "FollowerConfig", "PathFollower", "Plan", "PlanContext", "Planner", "PlannerConfig", "PlannerName", "VelocityLimits",
    "expected_improvement", "front_loading", "make_planner", "orienteer", "plan_global", "plan_local", "select_plan",
    "sequence_value", "ucb",
]
