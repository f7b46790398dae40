"""The lag fitted in flight (apf_mav.control.response): a vehicle slower than its autopilot's
model is planned as slow as it is, and never as faster than the model.

The vehicles here are simulated apart from the fit's own model: a dead time, a first-order
lag stepped at 100 Hz, velocities sampled at 10 Hz with noise (PX4 SITL's: ~0.3 m/s RMS
against the setpoints' lag model, fitted to a flight's log) and optionally latency, as
telemetry gives them, the fit ticking at 20 Hz."""

from __future__ import annotations

import numpy as np
import pytest

from apf_mav.control.barrier import Lag
from apf_mav.control.response import FACTORS, ResponseFit
from tests.control.airframes import MOCK, PX4

PERIOD = 0.05
SIM_DT = 0.01


def _setpoint(t: float) -> np.ndarray:
    """A mission's setpoints: legs of ±1.5 m/s every 4 s across, a slow weave along."""
    return np.array([1.5 * np.sign(np.sin(t * 2 * np.pi / 8)), 0.8 * np.cos(t / 3), 0.0])


def _fit(
    truth: Lag, model: Lag, seconds: float = 60.0, noise: float = 0.3, latency: float = 0.0,
    hover: bool = False,
) -> tuple[ResponseFit, list[float]]:  # fmt: skip
    """The fit of a vehicle with the ``truth`` response, its model ``model``, after
    ``seconds`` of setpoints (``hover``: zero throughout); and the planned τ after each
    tick."""
    rng = np.random.default_rng(7)
    fit = ResponseFit.start([model], PERIOD)
    per_tick = round(PERIOD / SIM_DT)
    delay = round(truth.dead_time / SIM_DT)
    late = round(latency / SIM_DT)
    v = np.zeros(3)
    queue = [np.zeros(3)] * delay
    track = [v.copy()]
    planned: list[float] = []
    for k in range(round(seconds / PERIOD)):
        fresh = k % 2 == 0  # telemetry at 10 Hz
        seen = track[max(0, len(track) - 1 - late)] + rng.normal(0.0, noise, 3)
        fit = fit.observed(seen[None], np.array([fresh]))
        planned.append(float(fit.tau[0]))
        sp = np.zeros(3) if hover else _setpoint(k * PERIOD)
        fit = fit.sent(sp[None])
        for _ in range(per_tick):
            queue.append(sp)
            target = queue.pop(0)
            dv = (target - v) * SIM_DT / truth.tau
            dv *= min(1.0, truth.accel * SIM_DT / max(float(np.linalg.norm(dv)), 1e-12))
            v = v + dv
            track.append(v.copy())
    return fit, planned


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    ("truth", "model"),
    [(PX4, PX4), (MOCK, PX4), (Lag(0.33, 0.45, 2.5), Lag(0.33, 0.45, 2.5))],
    ids=["as-modelled", "faster", "arducopter"],
)
def test_a_vehicle_as_fast_as_its_model_or_faster_is_planned_with_the_model(
    truth: Lag, model: Lag
) -> None:
    """Never a faster lag than the model's, and no change from noise: a minute of legs, the
    model's τ throughout."""
    fit, planned = _fit(truth, model)
    assert set(planned) == {model.tau}
    assert fit.evidence[0] > 100  # the legs did carry evidence


@pytest.mark.timeout(30)
def test_telemetry_latency_counts_as_lag() -> None:
    """Samples 0.2 s old: the barrier plans from them, so the vehicle is planned slower than
    its model though its airframe is as modelled."""
    _, planned = _fit(PX4, PX4, latency=0.2)
    assert planned[-1] >= PX4.tau + 0.1


@pytest.mark.timeout(30)
@pytest.mark.parametrize("tau", [1.0, 1.15, 1.5])
def test_a_slower_vehicle_is_planned_at_least_as_slow_as_it_is(tau: float) -> None:
    """PX4 modelled at 0.1 s + 0.75 s, the vehicle following with τ up to 1.5 s (CI's loaded
    SIH: 0.9-1.15 s): within a minute the fit is within one candidate step of its τ, and
    from the third leg (16 s) on it plans the vehicle slower than the model, ever slower."""
    truth = Lag(0.1, tau, 2.5)
    step = (FACTORS[1] - FACTORS[0]) * PX4.tau
    fit, planned = _fit(truth, PX4)
    assert abs(fit.tau[0] - tau) <= step, fit.tau
    settled = planned[round(16.0 / PERIOD) :]
    assert min(settled) > PX4.tau, min(settled)
    assert max(settled) <= tau + step and np.all(np.diff(settled) >= 0), sorted(set(settled))


@pytest.mark.timeout(30)
def test_a_vehicle_holding_one_setpoint_carries_no_evidence() -> None:
    """Hovering, every candidate lag stays alike: nothing to fit however slow the vehicle
    is or however noisy its velocity (0.5 m/s); the model is kept."""
    fit, planned = _fit(Lag(0.3, 2.0, 2.5), PX4, seconds=20.0, noise=0.5, hover=True)
    assert fit.evidence[0] == 0
    assert set(planned) == {PX4.tau}


@pytest.mark.timeout(30)
def test_only_the_vehicles_whose_setpoints_are_sent_here_are_fitted() -> None:
    """A vehicle another companion commands (its setpoints unknown here) is not fitted:
    its model is kept however it flies."""
    slow = Lag(0.1, 1.5, 2.5)
    fit = ResponseFit.start([PX4, PX4], PERIOD, sent_here=[True, False])
    v = np.zeros((2, 3))
    for k in range(round(30.0 / PERIOD)):
        fit = fit.observed(v.copy(), np.array([True, True]))
        sp = np.tile(_setpoint(k * PERIOD), (2, 1))
        fit = fit.sent(sp)
        v = v + (sp - v) * PERIOD / slow.tau
    assert fit.tau[0] > PX4.tau and fit.tau[1] == PX4.tau
    assert fit.factor[1] == 1.0 and fit.factor[0] in FACTORS
