"""How each vehicle really follows its setpoints, measured in flight.

The velocity barrier plans with each autopilot's measured response
(:class:`~apf_mav.control.barrier.Lag`: PX4 ~0.1 s + τ 0.75 s on a quiet machine). A busy
machine slows a simulated autopilot down (three PX4 SIH instances on two loaded cores
followed with τ 0.9–1.15 s), and a heavy or worn airframe may be slower than its
autopilot's figure: planned as faster than it is, a vehicle keeps closing after the barrier
turned it round, and eats into the keep-out distance. So the flight measures the lag it
flies with and the barrier plans with the slower of that and the model (never a faster one).

:class:`ResponseFit` runs a bank of the barrier's own lag model per vehicle, the model's
τ × each of :data:`FACTORS`, on the setpoints sent. Every tick with a fresh position it
compares each candidate's horizontal displacement over the last :data:`WINDOW_S` with the
vehicle's measured one. Only a window in which the candidates disagree by :data:`SPREAD_M` or more
carries evidence (a vehicle at constant speed follows every lag alike); each such window's
squared error is smoothed per candidate over :data:`EVIDENCE_WINDOWS` of them, and a
candidate takes over from the one in use once its error is below :data:`SWITCH_RATIO` of
that one's. Position latency counts as lag, rightly: the barrier plans from those
positions.

Pure state, like the barrier's :class:`~apf_mav.control.barrier.Motion`: every method
returns a new fit. The flight logs each change (``replay --replan`` plans with the logged
τ, so it gives back the same setpoints).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from apf_mav.control.barrier import Lag, Motion
from apf_mav.core.geometry import FloatArray, IntArray

__all__ = [
    "EVIDENCE_WINDOWS",
    "FACTORS",
    "MIN_EVIDENCE",
    "SPREAD_M",
    "SWITCH_RATIO",
    "WINDOW_S",
    "ResponseFit",
    "planned_tau",
]

#: The candidate lags, as multiples of the model's τ: never faster than the model, up to
#: twice as slow, in eighths (a fit is within a sixteenth of the model's τ of the best).
FACTORS = tuple(1.0 + k / 8 for k in range(9))
#: The displacement compared: over this long (s).
WINDOW_S = 2.0
#: A window whose candidates' displacements differ by less than this (m) carries no
#: evidence (the fastest against the slowest).
SPREAD_M = 0.1
#: Each candidate's squared error is smoothed over about this many evidence windows.
EVIDENCE_WINDOWS = 20
#: A candidate replaces the one in use once its smoothed error is below this share of that
#: one's, after at least MIN_EVIDENCE evidence windows.
SWITCH_RATIO = 0.5
MIN_EVIDENCE = 10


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
    moved : (m, n, 3) each candidate's displacement since the start (m)
    measured, predicted, seen : the last w + 1 ticks' (n, 3) positions, (m, n, 3)
        displacements and (n,) freshness (w ticks: :data:`WINDOW_S`)
    error : (m, n) smoothed squared error of each candidate (nan: no evidence yet)
    evidence : (n,) the evidence windows seen
    choice : (n,) index of the candidate in use
    model_tau : (n,) s, each vehicle's model τ
    fitted : (n,) the vehicles fitted: those whose setpoints this process sends
    """

    bank: Motion
    moved: FloatArray
    measured: FloatArray
    predicted: FloatArray
    seen: np.ndarray
    error: FloatArray
    evidence: IntArray
    choice: IntArray
    model_tau: FloatArray
    fitted: np.ndarray

    @classmethod
    def start(
        cls, lags: Sequence[Lag], period: float, sent_here: Sequence[bool] | None = None
    ) -> ResponseFit:
        """Vehicles at rest following ``lags``, one setpoint every ``period`` s."""
        n, m = len(lags), len(FACTORS)
        bank = Motion.start(
            [replace(g, tau=g.tau * f) for f in FACTORS for g in lags], period
        )
        w = max(1, round(WINDOW_S / period))
        here = np.ones(n, dtype=bool) if sent_here is None else np.array(sent_here, dtype=bool)
        return cls(
            bank=bank,
            moved=np.zeros((m, n, 3)),
            measured=np.zeros((w + 1, n, 3)),
            predicted=np.zeros((w + 1, m, n, 3)),
            seen=np.zeros((w + 1, n), dtype=bool),
            error=np.full((m, n), np.nan),
            evidence=np.zeros(n, dtype=np.intp),
            choice=np.zeros(n, dtype=np.intp),
            model_tau=np.array([g.tau for g in lags], dtype=float),
            fitted=here,
        )

    @property
    def factor(self) -> FloatArray:
        """(n,) each vehicle's fitted τ as a multiple of its model's (one of
        :data:`FACTORS`, exact in the log's float32)."""
        out: FloatArray = np.asarray(FACTORS)[self.choice]
        return out

    @property
    def tau(self) -> FloatArray:
        """(n,) the τ (s) the barrier plans each vehicle with: its fitted one."""
        return planned_tau(self.model_tau, self.factor)

    def sent(self, setpoints: FloatArray) -> ResponseFit:
        """One tick later, ``setpoints`` (n, 3) having been sent now."""
        m = len(FACTORS)
        before = self.bank.velocity
        bank = self.bank.sent(np.tile(setpoints, (m, 1)))
        return self._moved_on(bank, before, self.bank.period)

    def later(self, seconds: float) -> ResponseFit:
        """``seconds`` further on with nothing new sent (a late tick)."""
        if seconds <= 0.0:
            return self
        before = self.bank.velocity
        return self._moved_on(self.bank.later(seconds), before, seconds)

    def _moved_on(self, bank: Motion, before: FloatArray, seconds: float) -> ResponseFit:
        m, n = self.moved.shape[:2]
        mean = 0.5 * (before + bank.velocity).reshape(m, n, 3)
        return replace(self, bank=bank, moved=self.moved + mean * seconds)

    def observed(self, positions: FloatArray, fresh: np.ndarray) -> ResponseFit:
        """The fit with this tick's ``positions`` (n, 3) taken in, ``fresh`` (n,) the
        vehicles whose sample is new (the others' are not compared)."""
        ok = np.asarray(fresh, dtype=bool) & np.isfinite(positions).all(axis=1)
        measured = np.concatenate([self.measured[1:], positions[None]])
        predicted = np.concatenate([self.predicted[1:], self.moved[None]])
        seen = np.concatenate([self.seen[1:], ok[None]])
        after = replace(self, measured=measured, predicted=predicted, seen=seen)
        compare = seen[0] & seen[-1] & self.fitted
        if not compare.any():
            return after
        # horizontally: where vehicles meet obstacles and each other (and autopilots
        # follow a climb with a response of its own)
        went = (measured[-1] - measured[0])[:, :2]  # (n, 2)
        would = (predicted[-1] - predicted[0])[..., :2]  # (m, n, 2)
        spread = np.linalg.norm(would[-1] - would[0], axis=-1)  # slowest against fastest
        evident = compare & (spread >= SPREAD_M)
        if not evident.any():
            return after
        sq = np.sum((would - went[None]) ** 2, axis=-1)  # (m, n)
        share = 1.0 / EVIDENCE_WINDOWS
        smoothed = np.where(np.isnan(self.error), sq, (1.0 - share) * self.error + share * sq)
        error = np.where(evident[None], smoothed, self.error)
        evidence = self.evidence + evident
        best = np.argmin(error, axis=0)  # every candidate has evidence where any has
        cols = np.arange(len(best))
        better = (
            evident
            & (evidence >= MIN_EVIDENCE)
            & (error[best, cols] < SWITCH_RATIO * error[self.choice, cols])
        )
        choice = np.where(better, best, self.choice).astype(np.intp)
        return replace(after, error=error, evidence=evidence, choice=choice)
