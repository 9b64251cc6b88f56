# CI: tiny planar runs in the open room on a 2-worker Ray instance (or the local pool):
#   seeker sweep scenarios/sweeps/ci_tiny.yaml --executor ray --workers 2 --out /tmp/ci_tiny
name: ci_tiny
description: open_room x fg, gp x 1 seed, 5 s budget, planar, 2 workers (Ray by default).
scenarios: [open_room]
models: [fg, gp]
planners: [hierarchical]
seeds: [0]
base: planar
set: [mission.time_budget_s=5]
workers: 2
executor: ray
