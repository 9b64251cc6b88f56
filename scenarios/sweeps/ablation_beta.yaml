# Ablation: the UCB exploration weight beta of the local policy (mu + beta * sigma^2).
# 3 (the paper's, the reference: the first override set) against 1 and 5.
# Factor graph, planar, 10 paired seeds per garage; 60 runs.
#   seeker sweep ablation_beta && seeker report runs/ablation_beta --csv docs/results/ablation_beta.csv
name: ablation_beta
description: fg x garage_a, garage_b x beta in {3 (reference), 1, 5} x 10 seeds, planar.
scenarios: [garage_a, garage_b]
models: [fg]
planners: [hierarchical]
seeds: 10
base: planar
overrides:
  - [seeker.planner_params.beta=3]
  - [seeker.planner_params.beta=1]
  - [seeker.planner_params.beta=5]
