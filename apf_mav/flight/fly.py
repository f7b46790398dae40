"""``fly()``: preflight a mission, connect its vehicles over MAVSDK 4, fly it."""

from __future__ import annotations

import asyncio
import signal
import time
from collections.abc import AsyncIterator, Callable, Sequence
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from pathlib import Path
from typing import Any, Protocol

from apf_mav.errors import FlightError
from apf_mav.flight.link import Record, VehicleLink
from apf_mav.flight.mavsdk_link import MavsdkFleet
from apf_mav.flight.result import EXIT_SIGINT, EXIT_SIGTERM, FlightLimits, FlightResult
from apf_mav.flight.sequence import Flight, FlightSnapshot
from apf_mav.logs.tlog import TlogWriter
from apf_mav.mission import Mission, check_flyable

__all__ = ["FlightMaker", "central_flight", "fly"]


class FlightMaker(Protocol):
    """Builds the flight over the connected links, as an async context (the onboard flight
    opens its peer bus around it). ``options`` are :class:`Flight`'s keyword arguments."""

    def __call__(
        self, mission: Mission, links: Sequence[VehicleLink], **options: Any
    ) -> AbstractAsyncContextManager[Flight]: ...


@asynccontextmanager
async def central_flight(
    mission: Mission, links: Sequence[VehicleLink], **options: Any
) -> AsyncIterator[Flight]:
    """The centralised flight: one process flies every vehicle."""
    yield Flight(mission, links, **options)


async def fly(
    mission: Mission,
    urls: Sequence[str],
    *,
    rate_hz: float | None = None,
    log_dir: str | Path | None = None,
    view: Callable[[FlightSnapshot], None] | None = None,
    limits: FlightLimits | None = None,
    on_tick: Callable[[Flight], None] | None = None,
    connect_timeout: float = 20.0,
    handle_signals: bool = False,
    started: Callable[[Flight], None] | None = None,
    vehicles: Sequence[int] | None = None,
    make_flight: FlightMaker = central_flight,
    log_tag: str | None = None,
    realtime_priority: int | None = None,
) -> FlightResult:
    """Preflight the mission, connect one URL per vehicle (mission order), fly it.

    ``vehicles`` (mission indexes, one URL each) connects only those (the onboard flight:
    its own); ``make_flight`` builds the flight on the links; ``log_tag`` goes into the
    .tlog's name (``<mission>-<tag>-<UTC>.tlog``); ``realtime_priority`` runs the control
    loop SCHED_FIFO at that priority (:mod:`apf_mav.flight.realtime`).

    With ``handle_signals`` SIGINT and SIGTERM hold the fleet and run ``on_abort`` (exit
    codes 130 and 143 in the result).
    """
    check_flyable(mission)
    chosen = list(range(len(mission.vehicles))) if vehicles is None else list(vehicles)
    if len(urls) != len(chosen):
        raise FlightError(f"{len(urls)} connection(s) for {len(chosen)} vehicles")
    origin = mission.origin
    assert origin is not None  # check_flyable
    tlog = None
    if log_dir is not None:
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        name = mission.name if log_tag is None else f"{mission.name}-{log_tag}"
        path = Path(log_dir) / f"{name}-{stamp}.tlog"
        tlog = TlogWriter(path, mission.flight.controller_system_id)
    holder: list[Flight] = []

    def record(rec: Record) -> None:
        if holder:
            holder[0].record(rec)

    loop = asyncio.get_running_loop()
    sigs = (signal.SIGINT, signal.SIGTERM) if handle_signals else ()
    pending: list[int] = []

    def on_signal(code: int) -> None:
        if holder:
            holder[0].interrupt(code)
        else:
            pending.append(code)

    for sig, code in zip(sigs, (EXIT_SIGINT, EXIT_SIGTERM), strict=False):
        loop.add_signal_handler(sig, on_signal, code)
    try:
        vs = [mission.vehicles[i] for i in chosen]
        connect = [(v.id, v.system_id, url) for v, url in zip(vs, urls, strict=True)]
        fleet = MavsdkFleet(
            origin,
            mission.flight.controller_system_id,
            connect,
            connect_timeout=connect_timeout,
            record=record,
        )
        async with fleet, make_flight(
            mission, fleet.links, rate_hz=rate_hz, tlog=tlog, view=view, limits=limits,
            on_tick=on_tick, realtime_priority=realtime_priority,
        ) as flight:  # fmt: skip
            holder.append(flight)
            if started is not None:
                started(flight)
            if pending:
                flight.interrupt(pending[0])
            if tlog is not None:
                tlog.statustext(f"apf-mav fly {mission.name}: {len(urls)} vehicle(s)")
            return await flight.run()
    finally:
        for sig in sigs:
            loop.remove_signal_handler(sig)
        if tlog is not None:
            tlog.close()
