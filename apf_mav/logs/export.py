"""A log out again: one CSV per vehicle (:func:`write_csv`), or re-sent as live MAVLink
(:func:`stream`) for QGroundControl or MAVProxy."""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np

from apf_mav.core.geometry import FloatArray
from apf_mav.errors import TelemetryError
from apf_mav.logs.replay import named_vehicles
from apf_mav.logs.series import TelemetryLog, hold
from apf_mav.mission import Mission

__all__ = ["STREAM_SCHEMES", "stream", "stream_url_problem", "write_csv"]

#: The pymavlink connection schemes ``stream`` sends on (``mavutil.mavlink_connection``):
#: UDP to a listener (QGroundControl's 14550), UDP to whoever sends first, TCP out and in.
STREAM_SCHEMES = ("udpout:", "udpin:", "tcp:", "tcpin:")


def _cell(x: float) -> str:
    return "" if not math.isfinite(x) else f"{x:.6g}"


def write_csv(log: TelemetryLog, mission: Mission | None, directory: str | Path) -> list[Path]:
    """One CSV per vehicle, ``<system_id>-<id>.csv``: t, x, y, z, vx, vy, vz, mode, armed,
    then sp_vx, sp_vy, sp_vz (the setpoint in force) and each diagnostic (its last value;
    vectors as name_x, name_y, name_z) where present."""
    out_dir = Path(directory)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise TelemetryError(f"cannot create: {e.strerror or e}", file=out_dir) from None
    written: list[Path] = []
    for nv in named_vehicles(log, mission):
        v = nv.log
        header = ["t", "x", "y", "z", "vx", "vy", "vz", "mode", "armed"]
        cols: list[FloatArray] = []
        if len(v.setpoint_t):
            header += ["sp_vx", "sp_vy", "sp_vz"]
            held = hold(v.setpoint_t, v.setpoint_velocity, v.t, np.nan)
            cols += [held[:, c] for c in range(3)]
        for name, diag in sorted(v.diagnostics.items()):
            held = hold(diag.t, diag.values, v.t, np.nan)
            if held.ndim == 1:
                header.append(name)
                cols.append(held)
            else:
                header += [f"{name}_{c}" for c in "xyz"]
                cols += [held[:, c] for c in range(3)]
        mode = v.mode_at(v.t)
        armed = v.armed_at(v.t)
        path = out_dir / f"{nv.system_id}-{nv.id}.csv"
        try:
            with path.open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                base = np.column_stack([v.t[:, None], v.position, v.velocity])
                extra = np.column_stack(cols) if cols else np.zeros((len(v.t), 0))
                for row, m, a, ex in zip(base, mode, armed, extra, strict=True):
                    w.writerow(
                        [
                            f"{row[0]:.6f}",
                            *(f"{x:.4f}" for x in row[1:7]),
                            m,
                            int(a),
                            *map(_cell, ex),
                        ]
                    )
        except OSError as e:
            raise TelemetryError(f"cannot write: {e.strerror or e}", file=path) from None
        written.append(path)
    return written


def stream_url_problem(url: str) -> str | None:
    """What is wrong with ``url`` as a place to stream to, or ``None``: one of
    :data:`STREAM_SCHEMES`, then ``host:port`` with a port in 1–65535 (pymavlink would
    otherwise try a serial device, or fail with a message about something else)."""
    accepted = ", ".join(f"{s}HOST:PORT" for s in STREAM_SCHEMES)
    scheme = next((s for s in STREAM_SCHEMES if url.startswith(s)), None)
    if scheme is None:
        return f"not a stream URL (use one of {accepted})"
    host, sep, port = url[len(scheme) :].rpartition(":")
    if not sep or not host:
        return f"expected {scheme}HOST:PORT (e.g. {scheme}127.0.0.1:14550)"
    if not port.isdigit() or not 0 < int(port) < 65536:
        return f"port {port!r} is not a number in 1-65535"
    return None


def stream(log: TelemetryLog, url: str, speed: float = 1.0) -> int:
    """Re-send every valid record as live MAVLink to ``url`` (see
    :func:`stream_url_problem`, e.g. ``udpout:127.0.0.1:14550``), at the recorded timing
    divided by ``speed``; returns the number of packets sent."""
    from pymavlink import mavutil

    if log.format != "tlog":
        raise TelemetryError("--stream re-sends .tlog records; this log is a ULog", file=log.path)
    if not (speed > 0 and math.isfinite(speed)):
        raise TelemetryError(f"--speed must be > 0 and finite (got {speed:g})")
    problem = stream_url_problem(url)
    if problem is not None:
        raise TelemetryError(f"--stream {url}: {problem}")
    try:
        conn = mavutil.mavlink_connection(url)
    except Exception as e:  # pymavlink raises whatever the transport raises
        raise TelemetryError(f"cannot open {url!r}: {e}") from None
    sent = 0
    try:
        began = time.monotonic()
        for t, packet in log.packets():
            delay = began + t / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            conn.write(packet)
            sent += 1
    finally:
        conn.close()
    return sent


# --- plot ---------------------------------------------------------------------------------
