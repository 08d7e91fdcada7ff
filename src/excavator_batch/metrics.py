"""The figures of one batch run as flat, named values: one row of a results table.

Units are in the names (``_m``, ``_ms``, ``_pct``, ``_nm``); a job the run did not have leaves its
columns out. Flow columns are per topic the links carried (``odom_loss_pct``,
``cmd_vel_delay_p99_ms``, ...).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from excavator_batch.runner import BatchResult, mission_done
from excavator_common.stats import percentiles
from network_emulator.statistics import FlowStatistics

JOINTS = ("boom", "stick", "bucket")


def flow_metrics(flow: FlowStatistics) -> dict[str, Any]:
    """Packets sent and lost by the channel, loss [%] and one-way delay percentiles [ms] (NaN with
    nothing delivered)."""
    delays = percentiles(np.asarray(flow.delays_s()) * 1e3)
    values: dict[str, Any] = {"sent": flow.sent, "dropped": flow.dropped,
                              "loss_pct": 100.0 * flow.dropped / max(flow.sent, 1)}
    values.update({f"delay_{k}_ms": delays.get(k, math.nan) for k in ("p50", "p95", "p99", "max")})
    return values


def run_metrics(result: BatchResult) -> dict[str, Any]:
    """Every figure of a run: the base mission's outcome (``base_done`` 1 or 0, so that a report's
    mean is the share of missions done), tracking, stops (``watchdog_stops`` of them by the
    watchdog), refusals (``stale_refused`` of them as stale) and the commands' age at the machine,
    the arm's O3/O4 errors and torques, the camera's frames and their latency at the remote side,
    the bit rate of each traffic class (``video_kbps``, both links), each carried flow's loss and
    delays."""
    row: dict[str, Any] = {"simulated_s": result.simulated_s}
    if result.status is not None:
        errors = result.position_errors_m
        ages = percentiles(np.asarray(result.command_ages_s) * 1e3, (50, 95))
        row.update({"base_state": result.status.state.value, "base_done": int(mission_done(result)),
                    "error_mean_m": result.mean_error_m,
                    "error_max_m": result.max_error_m, "error_final_m": errors[-1] if errors else math.nan,
                    "base_stops": result.base_stops, "watchdog_stops": result.watchdog_stops,
                    "base_refused": result.base_refused, "stale_refused": result.stale_refused,
                    "command_age_p50_ms": ages.get("p50", math.nan), "command_age_p95_ms": ages.get("p95", math.nan)})
    if result.frames_sent:
        latency = percentiles(np.asarray(result.frame_latencies_s) * 1e3, (50, 95))
        row.update({"frames_sent": result.frames_sent, "frames_delivered": len(result.frame_latencies_s),
                    "frame_latency_p50_ms": latency.get("p50", math.nan),
                    "frame_latency_p95_ms": latency.get("p95", math.nan),
                    "camera_rung": result.camera_rung if result.camera_rung is not None else math.nan})
    if result.simulated_s > 0:
        row.update({f"{cls}_kbps": 8e-3 * n / result.simulated_s for cls, n in sorted(result.class_bytes.items())})
    if result.arm is not None:
        m = result.arm.metrics
        row.update({"arm_state": result.arm_state or "unfinished",
                    **{k: m[k] for k in ("o3_mean_m", "o3_max_m", "o4_mean_m", "o4_max_m")},
                    "arm_stale_periods": m["stale_periods"]})
        for key in ("torque_rms_nm", "torque_peak_nm", "chatter_nm"):
            row.update({f"{key[:-3]}_{joint}_nm": float(v) for joint, v in zip(JOINTS, m[key])})
    for name, flow in result.flows.items():
        row.update({f"{name}_{k}": v for k, v in flow_metrics(flow).items()})
    return row
