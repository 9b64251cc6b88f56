# Ablation: how sensitive the conclusions are to the world's realism. The radio model at its
# default (the reference: the first, empty override set) against reflections of order 1 only.
# Factor graph, planar, 10 paired seeds per garage; 40 runs.
#   seeker sweep ablation_reflection && seeker report runs/ablation_reflection --csv docs/results/ablation_reflection.csv
name: ablation_reflection
description: fg x garage_a, garage_b x radio model {default (reference), max_reflection_order 1} x 10 seeds, planar.
scenarios: [garage_a, garage_b]
models: [fg]
planners: [hierarchical]
seeds: 10
base: planar
overrides:
  - []
  - [radio.max_reflection_order=1]
