# Ablation: which level of the hierarchical planner earns the result. Both policies competing
# (the reference: the first override set) against the local UCB policy only and the global EI
# frontier policy only. Factor graph, planar, 10 paired seeds per garage; 60 runs.
#   seeker sweep ablation_policies && seeker report runs/ablation_policies --csv docs/results/ablation_policies.csv
name: ablation_policies
description: fg x garage_a, garage_b x policies in {both (reference), local, global} x 10 seeds, planar.
scenarios: [garage_a, garage_b]
models: [fg]
planners: [hierarchical]
seeds: 10
base: planar
overrides:
  - [seeker.planner_params.policies=both]
  - [seeker.planner_params.policies=local]
  - [seeker.planner_params.policies=global]
