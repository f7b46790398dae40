"""How each vehicle really follows its setpoints, measured in flight.

The velocity barrier plans with each autopilot's measured response
(:class:`~apf_mav.control.barrier.Lag`: PX4 ~0.1 s + τ 0.75 s on a quiet machine). A busy
machine slows a simulated autopilot down (three PX4 SIH instances on two loaded cores
followed with τ 0.9–1.15 s), and a heavy or worn airframe may be slower than its
autopilot's figure: planned as faster than it is, a vehicle keeps closing after the barrier
turned it round, and eats into the keep-out distance. So the flight fits the lag it flies
with and the barrier plans with the slower of the fit and the model (never a faster one).

:class:`ResponseFit` runs a bank of the barrier's own lag model per vehicle, the model's
τ × each of :data:`FACTORS`, on the setpoints sent, and compares each candidate's
horizontal velocity with the vehicle's reported one at every fresh sample. Only a tick at
which the candidates differ by :data:`SPREAD_MPS` or more carries evidence (at constant
velocity every lag moves alike: hovering or cruising gives nothing to fit). Each
candidate's squared error is averaged over the evidence (the last :data:`EVIDENCE_S` of it
once there is more), and a candidate takes over from the one in use once its error is below
:data:`SWITCH_RATIO` of that one's, after :data:`MIN_EVIDENCE_S` of evidence.

Velocities, not positions: PX4's positions wander by ±0.3 m (GPS and EKF), more than a
lag's displacement, while its velocity follows the setpoint directly. An autopilot's
velocity can be off by decimetres a second, which is why the barrier's own velocity is the
model's; over seconds of evidence that offset adds nearly alike to every candidate's error.
Telemetry latency counts as lag, rightly: the barrier plans from those samples.

Pure state, like the barrier's :class:`~apf_mav.control.barrier.Motion`: every method
returns a new fit. The flight logs each change (``replay --replan`` plans with the logged
factors, so it gives back the same setpoints).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from apf_mav.control.barrier import Lag, Motion
from apf_mav.core.geometry import FloatArray, IntArray

__all__ = [
    "EVIDENCE_S",
    "FACTORS",
    "MIN_EVIDENCE_S",
    "SPREAD_MPS",
    "SWITCH_RATIO",
    "ResponseFit",
    "planned_tau",
]

#: The candidate lags, as multiples of the model's τ: never faster than the model, up to
#: twice as slow, in eighths (exact in the log's float32).
FACTORS = tuple(1.0 + k / 8 for k in range(9))
#: A tick whose candidates' horizontal velocities differ by less than this (m/s), the
#: fastest against the slowest, carries no evidence.
SPREAD_MPS = 0.1
#: Each candidate's squared error is averaged over the evidence so far and, once there is
#: more than this much (s of evidence ticks), smoothed over this long.
EVIDENCE_S = 20.0
#: A candidate replaces the one in use once its error is below this share of that one's,
#: after at least MIN_EVIDENCE_S of evidence.
SWITCH_RATIO = 0.98
MIN_EVIDENCE_S = 5.0


def planned_tau(model_tau: FloatArray, factor: FloatArray) -> FloatArray:
    """(n,) the τ (s) planned with: the model's × the fitted ``factor`` (replay --replan
    computes it so from the logged factors, to the bit)."""
    out: FloatArray = np.asarray(model_tau, dtype=float) * np.asarray(factor, dtype=float)
    return out


@dataclass(frozen=True)
class ResponseFit:
    """The lag fitted to each of n vehicles over m = len(:data:`FACTORS`) candidates.

    Attributes
    ----------
    bank : the candidates' lag models, m × n vehicles (candidate c of vehicle i: row
        c·n + i), run on the setpoints sent
    error : (m, n) each candidate's mean squared horizontal velocity error (m²/s²)
    evidence : (n,) the evidence ticks taken in
    choice : (n,) index of the candidate in use
    model_tau : (n,) s, each vehicle's model τ
    fitted : (n,) the vehicles fitted: those whose setpoints this process sends
    horizon, least : evidence ticks in EVIDENCE_S and in MIN_EVIDENCE_S
    """

    bank: Motion
    error: FloatArray
    evidence: IntArray
    choice: IntArray
    model_tau: FloatArray
    fitted: np.ndarray
    horizon: int
    least: int

    @classmethod
    def start(
        cls, lags: Sequence[Lag], period: float, sent_here: Sequence[bool] | None = None
    ) -> ResponseFit:
        """Vehicles at rest following ``lags``, one setpoint every ``period`` s;
        ``sent_here`` (all if not given): the vehicles whose setpoints this process sends."""
        n, m = len(lags), len(FACTORS)
        here = np.ones(n, dtype=bool) if sent_here is None else np.array(sent_here, dtype=bool)
        return cls(
            bank=Motion.start([replace(g, tau=g.tau * f) for f in FACTORS for g in lags], period),
            error=np.zeros((m, n)),
            evidence=np.zeros(n, dtype=np.intp),
            choice=np.zeros(n, dtype=np.intp),
            model_tau=np.array([g.tau for g in lags], dtype=float),
            fitted=here,
            horizon=max(1, round(EVIDENCE_S / period)),
            least=max(1, round(MIN_EVIDENCE_S / period)),
        )

    @property
    def factor(self) -> FloatArray:
        """(n,) each vehicle's fitted τ as a multiple of its model's (one of
        :data:`FACTORS`)."""
        out: FloatArray = np.asarray(FACTORS)[self.choice]
        return out

    @property
    def tau(self) -> FloatArray:
        """(n,) the τ (s) the barrier plans each vehicle with: its fitted one."""
        return planned_tau(self.model_tau, self.factor)

    def sent(self, setpoints: FloatArray) -> ResponseFit:
        """One tick later, ``setpoints`` (n, 3) having been sent now."""
        return replace(self, bank=self.bank.sent(np.tile(setpoints, (len(FACTORS), 1))))

    def later(self, seconds: float) -> ResponseFit:
        """``seconds`` further on with nothing new sent (a late tick)."""
        return replace(self, bank=self.bank.later(seconds))

    def observed(self, velocities: FloatArray, fresh: np.ndarray) -> ResponseFit:
        """The fit with this tick's reported ENU ``velocities`` (n, 3) taken in, ``fresh``
        (n,) the vehicles whose sample is new (the others' are not compared)."""
        m, n = self.error.shape
        ok = np.asarray(fresh, dtype=bool) & np.isfinite(velocities).all(axis=1) & self.fitted
        would = self.bank.velocity.reshape(m, n, 3)[..., :2]
        spread = np.linalg.norm(would[-1] - would[0], axis=-1)  # slowest against fastest
        evident = ok & (spread >= SPREAD_MPS)
        if not evident.any():
            return self
        sq = np.sum((would - velocities[None, :, :2]) ** 2, axis=-1)  # (m, n)
        evidence = self.evidence + evident
        share = 1.0 / np.minimum(np.maximum(evidence, 1), self.horizon)
        error = np.where(evident[None], self.error + share * (sq - self.error), self.error)
        best = np.argmin(error, axis=0)
        cols = np.arange(n)
        better = (
            evident
            & (evidence >= self.least)
            & (error[best, cols] < SWITCH_RATIO * error[self.choice, cols])
        )
        choice = np.where(better, best, self.choice).astype(np.intp)
        return replace(self, error=error, evidence=evidence, choice=choice)
