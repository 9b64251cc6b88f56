# CI: a tiny version of the paper's pipeline in the open room, a few seconds per run: the three
# models x two override sets (an ablation axis) x two paired seeds, 4 s budget, planar base,
# zero latency (reproducible), 2 workers on Ray (or the local pool with --executor local):
#   seeker sweep scenarios/sweeps/ci_tiny.yaml --out /tmp/ci_tiny && seeker report /tmp/ci_tiny --csv /tmp/ci_tiny.csv
name: ci_tiny
description: open_room x fg, gp, gp_limited x beta in {3 (reference), 1} x 2 seeds, 4 s budget, planar, 2 workers (Ray by default).
scenarios: [open_room]
models: [fg, gp, gp_limited]
planners: [hierarchical]
seeds: 2
base: planar
set: [mission.time_budget_s=4, seeker.planner_params.latency=zero]
overrides:
  - [seeker.planner_params.beta=3]
  - [seeker.planner_params.beta=1]
workers: 2
executor: ray
