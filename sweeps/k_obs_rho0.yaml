# K_obs × ρ₀ over the forest and Table 2's rows: the classic APF and robust on the same
# layouts. apf-mav sweep sweeps/k_obs_rho0.yaml --plot k_obs_rho0.png
rows: [near, type1, type2, formation, forest]
trials: 50
seed: 0
methods: [traditional, robust]
grid:
  planner.k_obs: [5.0, 10.0, 20.0]   # the default is 10
  planner.rho_0: [2.0, 3.0, 5.0]     # the default is 3 m
