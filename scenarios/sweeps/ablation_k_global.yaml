# Ablation: k_g, the number of global nodes nearest the robot that feed the local graph.
# 200 (the default, the reference: the first override set) against 50, 100 and 400.
# Factor graph, planar, 10 paired seeds per garage; 80 runs.
#   seeker sweep ablation_k_global && seeker report runs/ablation_k_global --csv docs/results/ablation_k_global.csv
name: ablation_k_global
description: fg x garage_a, garage_b x k_global in {200 (reference), 50, 100, 400} x 10 seeds, planar.
scenarios: [garage_a, garage_b]
models: [fg]
planners: [hierarchical]
seeds: 10
base: planar
overrides:
  - [seeker.model_params.k_global=200]
  - [seeker.model_params.k_global=50]
  - [seeker.model_params.k_global=100]
  - [seeker.model_params.k_global=400]
