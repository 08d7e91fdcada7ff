"""Batch run of the arm following the dig cycle, on one deterministic discrete-event clock.

Joint states are sampled every 10 ms (clock-driven). With the controller at the machine
(``placement="machine"``) each sample is answered at once; with ``placement="remote"`` the sample
crosses the uplink channel, the controller answers on arrival (event-driven) and the torque
command applies when it arrives back at the machine (event-driven actuator). The plant is
integrated with fixed RK4 substeps; its true payload is unknown to the controllers.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Sequence

import numpy as np

from excavator_arm_control.computed_torque import ComputedTorqueController, CtcGains
from excavator_arm_control.robust import RobustController, RobustGains
from excavator_arm_control.trajectory import QuinticTrajectory
from excavator_plant.arm_model import ArmModel, ArmParams, SoilParams
from excavator_plant.arm_plant import ArmActuatorLimits, ArmPlant
from network_emulator.channels import ChannelModel, IdealChannel

NS = 1_000_000_000
ControllerKind = Literal["ctc", "rc"]


@dataclass(frozen=True)
class ArmScenario:
    """One arm run: the plant's truth, the controller and where it runs."""

    controller: ControllerKind = "ctc"
    payload_kg: float = 0.0
    robust: RobustGains = RobustGains()
    ctc: CtcGains = CtcGains()
    soil: SoilParams = SoilParams()
    limits: ArmActuatorLimits = ArmActuatorLimits()
    step_s: float = 0.001
    sample_period_s: float = 0.01
    placement: Literal["machine", "remote"] = "machine"
    reference_time: Literal["stamp", "arrival"] = "stamp"
    tail_s: float = 1.0


@dataclass
class ArmResult:
    """Time series of one run (one row per joint sample) and its figures."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    torque: np.ndarray
    o3_error_m: np.ndarray
    o4_error_m: np.ndarray
    o3: np.ndarray
    o3_ref: np.ndarray
    stale_periods: int
    metrics: dict[str, Any] = field(default_factory=dict)


def _metrics(r: ArmResult) -> dict[str, Any]:
    tau = r.torque
    return {
        "o3_max_m": float(r.o3_error_m.max()), "o3_mean_m": float(r.o3_error_m.mean()),
        "o4_max_m": float(r.o4_error_m.max()), "o4_mean_m": float(r.o4_error_m.mean()),
        "torque_rms_nm": np.sqrt((tau ** 2).mean(axis=0)).tolist(),
        "torque_peak_nm": np.abs(tau).max(axis=0).tolist(),
        # Chattering: mean change of the applied torque from one control period to the next.
        "chatter_nm": np.abs(np.diff(tau, axis=0)).mean(axis=0).tolist(),
        "stale_periods": r.stale_periods,
    }


def run_arm(scenario: ArmScenario, trajectory: QuinticTrajectory, params: ArmParams = ArmParams(), *,
            uplink: ChannelModel | None = None, downlink: ChannelModel | None = None,
            on_sample: Callable[[int, tuple[float, ...], tuple[float, ...]], None] | None = None) -> ArmResult:
    """Run ``trajectory`` to its end plus ``tail_s``; return the time series and metrics."""
    truth = ArmModel(params.with_payload(scenario.payload_kg))
    nominal = ArmModel(params.with_payload(0.0))
    plant = ArmPlant(truth, scenario.soil, step_s=scenario.step_s, limits=scenario.limits,
                     q0=trajectory.sample(0.0).q)
    if scenario.controller == "ctc":
        controller: Any = ComputedTorqueController(nominal, scenario.ctc)
    else:
        controller = RobustController(params.with_payload(0.0), scenario.robust)
    remote = scenario.placement == "remote"
    up, down = (uplink or IdealChannel(), downlink or IdealChannel()) if remote else (None, None)
    heap: list[tuple[int, int, Callable[..., None], tuple[Any, ...]]] = []
    seq = itertools.count()
    rows: list[tuple[Any, ...]] = []
    fresh = [False]
    stale = [0]

    def at(t_ns: int, fn: Callable[..., None], *args: Any) -> None:
        heapq.heappush(heap, (t_ns, next(seq), fn, args))

    def apply(t_ns: int, tau: Sequence[float]) -> None:
        plant.advance_to(t_ns / NS)
        plant.apply_torque(tau)
        fresh[0] = True

    def control(t_ns: int, sample_ns: int, q: tuple[float, ...], dq: tuple[float, ...]) -> None:
        t_ref = sample_ns if scenario.reference_time == "stamp" else t_ns
        tau = tuple(controller.torque(q, dq, trajectory.sample(t_ref / NS)))
        if not remote:
            apply(t_ns, tau)
            return
        arrival = down.transmit(t_ns / NS, 64)
        if arrival is not None:
            at(max(t_ns, round(arrival * NS)), apply, tau)

    period_ns = round(scenario.sample_period_s * NS)
    end_ns = round((trajectory.duration_s + scenario.tail_s) * NS)

    def sample(t_ns: int) -> None:
        plant.advance_to(t_ns / NS)
        q, dq = plant.q, plant.dq
        if t_ns > 0 and not fresh[0]:
            stale[0] += 1
        fresh[0] = False
        ref = trajectory.sample(t_ns / NS)
        rows.append((t_ns / NS, q, ref.q, plant.torque))
        if on_sample is not None:
            on_sample(t_ns, q, dq)
        if remote:
            arrival = up.transmit(t_ns / NS, 98)
            if arrival is not None:
                at(max(t_ns, round(arrival * NS)), control, t_ns, q, dq)
        else:
            control(t_ns, t_ns, q, dq)
        if t_ns + period_ns <= end_ns:
            at(t_ns + period_ns, sample)

    at(0, sample)
    while heap:
        t_ns, _, fn, args = heapq.heappop(heap)
        fn(t_ns, *args)

    t = np.array([r[0] for r in rows])
    q = np.array([r[1] for r in rows])
    q_ref = np.array([r[2] for r in rows])
    o3 = np.array([truth.points(x)["O3"] for x in q])
    o3_ref = np.array([truth.points(x)["O3"] for x in q_ref])
    o4 = np.array([truth.points(x)["O4"] for x in q])
    o4_ref = np.array([truth.points(x)["O4"] for x in q_ref])
    result = ArmResult(t, q, q_ref, np.array([r[3] for r in rows]), np.linalg.norm(o3 - o3_ref, axis=1),
                       np.linalg.norm(o4 - o4_ref, axis=1), o3, o3_ref, stale[0])
    result.metrics = _metrics(result)
    return result
