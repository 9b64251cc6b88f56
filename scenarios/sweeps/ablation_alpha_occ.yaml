# Ablation: obstacle uncertainty in the local graph's links. alpha_occ = 0.5 (the default, the
# reference: the first override set) against 0 (links ignore the occupancy belief).
# Factor graph, planar, 10 paired seeds per garage; 40 runs.
#   seeker sweep ablation_alpha_occ && seeker report runs/ablation_alpha_occ --csv docs/results/ablation_alpha_occ.csv
name: ablation_alpha_occ
description: fg x garage_a, garage_b x alpha_occ in {0.5 (reference), 0} x 10 seeds, planar.
scenarios: [garage_a, garage_b]
models: [fg]
planners: [hierarchical]
seeds: 10
base: planar
overrides:
  - [seeker.model_params.alpha_occ=0.5]
  - [seeker.model_params.alpha_occ=0]
