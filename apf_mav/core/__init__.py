"""The pure core: obstacle geometry, potential fields, local-minimum tools, formation slots.

No I/O and nothing above it: every function takes and returns numpy arrays in the world
frame (ENU metres, docs/design.md §2).

- :mod:`~apf_mav.core.geometry` — the paper's ρ_obs and its gradient, true 3-D clearance,
  (drone, obstacle) pair indexes (dense, or a k-d tree beyond a few dozen obstacles);
- :mod:`~apf_mav.core.fields` — attractive, obstacle and inter-drone potentials and forces;
- :mod:`~apf_mav.core.minima` — Type 1 / Type 2 escapes, boundary following, breadcrumbs;
- :mod:`~apf_mav.core.formation` — l-α-β slots;
- :mod:`~apf_mav.core.projection` — the least change that puts vectors into half-spaces
  (the planner's collision guard and the flight's velocity barrier).
"""
