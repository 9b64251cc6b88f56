# The paper's simulation experiment on the legged base: does the result survive the legs? As
# paper_sim (fg, gp, gp_limited with k_g = 200, hierarchical, measured latency), 5 paired seeds.
# 30 runs of 600 s sim time.
#   seeker sweep paper_sim_legged --out runs/paper_sim_legged && seeker report runs/paper_sim_legged --csv docs/results/paper_sim_legged.csv
name: paper_sim_legged
description: garage_a and garage_b x fg, gp, gp_limited (k_g = 200) x 5 seeds, hierarchical, legged base, measured latency.
scenarios: [garage_a, garage_b]
models: [fg, gp, gp_limited]
planners: [hierarchical]
seeds: 5
base: legged
set: [seeker.planner_params.latency=measured]
