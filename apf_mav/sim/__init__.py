"""Offline: the simulator (ideal kinematics at the paper's fixed step) and the evaluation
of Table 2 on randomised layouts.

- :mod:`~apf_mav.sim.simulate` — :func:`simulate`, :func:`simulate_batch`, outcomes;
- :mod:`~apf_mav.sim.evaluate` — the scenario generators, success rates, ablation.
"""

from apf_mav.sim.simulate import OUTCOMES, Outcome, SimResult, simulate, simulate_batch

__all__ = ["OUTCOMES", "Outcome", "SimResult", "simulate", "simulate_batch"]
