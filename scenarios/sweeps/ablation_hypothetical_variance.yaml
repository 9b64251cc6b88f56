# Ablation: the variance of a hypothetical measurement's unary factor in the planner's
# conditioning: the node's prior (posterior before the hypotheticals, the paper's Algorithm 3;
# the default, the reference: the first override set) against the measurement variance meas_var.
# Factor graph, planar, 10 paired seeds per garage; 40 runs.
#   seeker sweep ablation_hypothetical_variance && seeker report runs/ablation_hypothetical_variance --csv docs/results/ablation_hypothetical_variance.csv
name: ablation_hypothetical_variance
description: fg x garage_a, garage_b x hypothetical_variance in {prior (reference), measurement} x 10 seeds, planar.
scenarios: [garage_a, garage_b]
models: [fg]
planners: [hierarchical]
seeds: 10
base: planar
overrides:
  - [seeker.model_params.hypothetical_variance=prior]
  - [seeker.model_params.hypothetical_variance=measurement]
