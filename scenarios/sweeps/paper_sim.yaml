# The paper's simulation experiment (its "simulation results" figure), on the planar base as the
# paper's own simulation moved a simulated robot over measured data: the garage with the
# transmitter at location A and at location B, the factor graph against the full GP and the GP
# limited to the k_g = 200 nearest measurements (gp_limited's default limit_k), the hierarchical
# planner, measured planning latency (the default: a faster model plans more often). Paired
# seeds: a seed fixes the start, the sensor noise and the fading for every model.
# 120 runs of 600 s sim time.
#   seeker sweep paper_sim --out runs/paper_sim && seeker report runs/paper_sim --csv docs/results/paper_sim.csv
name: paper_sim
description: garage_a and garage_b x fg, gp, gp_limited (k_g = 200) x 20 seeds, hierarchical, planar base, measured latency.
scenarios: [garage_a, garage_b]
models: [fg, gp, gp_limited]
planners: [hierarchical]
seeds: 20
base: planar
set: [seeker.planner_params.latency=measured]
