"""The machine side: the plant with its local fallbacks, and the velocity loop with its supervisor.

:class:`PlantSide` integrates the base and the arm and samples them on a clock (base pose every
0.05 s, wheel and arm joint states every 10 ms, the soil's force on the bucket every 0.05 s,
each stamped with its sample instant); torque commands apply on arrival. :class:`VelocityLoop`
runs the PI loop (14)-(19) on every wheel sample toward the setpoint its supervisor allows. Both
refuse, before anything is applied, a command that is stale or from the future (its stamp is the
machine's own sample it answers, so the age is the true round trip), malformed, or from a sender
that is not authorised; the velocity loop also clamps and slews every setpoint to the machine's
own limits.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from excavator_base_control.supervisor import STOPPED_STATES, CommandSupervisor, SupervisorState
from excavator_base_control.velocity_pi import SetpointShaper, VelocityGains, VelocityLoopSettings, VelocityPI
from excavator_common import names, topics
from excavator_common.guards import Authority, Log, Source, age_refusal, no_log
from excavator_common.values import (
    ERROR,
    NS,
    OK,
    WARN,
    Entry,
    JointSample,
    PoseSample,
    Status,
    TorqueCommand,
    VelocityCommand,
    Wrench,
    entry,
)
from excavator_plant.arm_actuator import RUNNING as ARM_RUNNING
from excavator_plant.arm_actuator import ArmActuator, HoldSettings
from excavator_plant.arm_model import ArmModel, ArmParams, SoilParams
from excavator_plant.arm_plant import ArmActuatorLimits, ArmPlant, ArmPlantSettings
from excavator_plant.base_model import BaseParams, BasePlant, body_velocity
from excavator_plant.sampling import PlantSettings, SampleClock
from excavator_plant.wheel_actuator import BrakeSettings, WheelActuator
from excavator_sides.stepper import Port, Stepper


def _finite(values: tuple[float, ...], n: int) -> bool:
    return len(values) == n and all(math.isfinite(v) for v in values)


# -- plant ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PlantAuthority:
    """Who may send the plant torque commands (node names, see SECURITY.md)."""

    wheel_torque_publishers: tuple[str, ...] = (names.VELOCITY_CONTROLLER,)
    arm_torque_publishers: tuple[str, ...] = (names.ARM_CONTROLLER, names.NETWORK_EMULATOR)


@dataclass(frozen=True)
class PlantConfig:
    """Everything the plant node reads from its parameters (groups are parameter prefixes)."""

    base: BaseParams = field(default_factory=BaseParams)
    plant: PlantSettings = field(default_factory=PlantSettings)
    wheel_brake: BrakeSettings = field(default_factory=BrakeSettings)
    arm: ArmParams = field(default_factory=ArmParams)
    arm_plant: ArmPlantSettings = field(default_factory=ArmPlantSettings)
    soil: SoilParams = field(default_factory=SoilParams)
    arm_limits: ArmActuatorLimits = field(default_factory=ArmActuatorLimits)
    arm_hold: HoldSettings = field(default_factory=HoldSettings)
    authority: PlantAuthority = field(default_factory=PlantAuthority)


class PlantSide(Stepper):
    """Base and arm in real time (or batch time): clock-driven samples, commands on arrival, and the
    machine's own fallbacks (wheel brake, arm hold) when commands stop.

    Nothing is integrated before :meth:`start`: plant time starts at the first sample, so the arm
    does not fall under gravity while the node waits for its subscribers.
    """

    node_name = names.PLANT

    def __init__(self, config: PlantConfig, log: Log = no_log) -> None:
        super().__init__(log)
        self.config = config
        s = config.plant
        self.base = BasePlant(config.base, step_s=s.integration_step_s,
                              initial_pose=(s.initial_x_m, s.initial_y_m, s.initial_theta_rad))
        self.wheels = WheelActuator(config.wheel_brake, config.base.torque_limit_nm)
        self.arm_enabled = config.arm_plant.enabled
        self.arm = ArmPlant(ArmModel(config.arm), config.soil, step_s=config.arm_plant.integration_step_s,
                            limits=config.arm_limits, q0=config.arm_plant.initial_q)
        self.arm_actuator = ArmActuator(ArmModel(config.arm.with_payload(0.0)), config.arm_hold)
        self._wheel_authority = Authority.of(config.authority.wheel_torque_publishers)
        self._arm_authority = Authority.of(config.authority.arm_torque_publishers)
        self.t0_ns: int | None = None
        self.arm_commands = 0               # arm torque commands applied so far
        self._clocks: dict[str, SampleClock] = {}
        self._braking = False
        self._arm_state = ""
        self._next_arm_status_ns = 0
        self.inputs = (Port(topics.WHEEL_TORQUE_CMD, self.on_wheel_torque, authority=True, max_rate_hz=1000.0),
                       Port(topics.machine(topics.ARM_TORQUE_CMD), self.on_arm_torque, authority=True,
                            max_rate_hz=1000.0))
        self.outputs = (topics.WHEEL_STATES, topics.machine(topics.ODOM), topics.machine(topics.JOINT_STATES),
                        topics.ARM_HOLD_STATUS, topics.machine(topics.BUCKET_WRENCH))

    # -- clock ------------------------------------------------------------------------------------
    @property
    def sample_grid_ns(self) -> int:
        """The greatest common divisor of the sample periods [ns]: every sample instant is the first
        one plus a whole number of these (10 ms with Table 3's periods)."""
        s = self.config.plant
        a = self.config.arm_plant
        periods = [s.wheel_period_s, s.pose_period_s] + ([a.sample_period_s, a.wrench_period_s] if self.arm_enabled else [])
        return math.gcd(*(round(p * NS) for p in periods))

    def start(self, now_ns: int, phase_ns: int = 0) -> int:
        """Start sampling on the next whole second after the start delay, plus ``phase_ns`` modulo
        :attr:`sample_grid_ns` (a real-time node passes its timer's phase, so that the timer wakes
        at the sample instants); returns the first instant."""
        s = self.config.plant
        first = ((now_ns + round(s.start_delay_s * NS)) // NS + 1) * NS + phase_ns % self.sample_grid_ns
        self.t0_ns = first
        self._clocks = {"wheel": SampleClock(s.wheel_period_s, first), "pose": SampleClock(s.pose_period_s, first)}
        if self.arm_enabled:
            self._clocks["arm"] = SampleClock(self.config.arm_plant.sample_period_s, first)
            self._clocks["wrench"] = SampleClock(self.config.arm_plant.wrench_period_s, first)
        return first

    @property
    def started(self) -> bool:
        return self.t0_ns is not None

    def _time(self, t_ns: int) -> float:
        assert self.t0_ns is not None
        return (t_ns - self.t0_ns) / NS

    def next_tick_ns(self) -> int | None:
        return min(c.next_ns for c in self._clocks.values()) if self._clocks else None

    def tick(self, now_ns: int) -> None:
        """Take every sample due up to ``now_ns``, in time order (wheels, then pose, then arm, then
        the bucket's force)."""
        clocks = self._clocks
        if not clocks:
            return
        wheel, pose, arm, wrench = clocks["wheel"], clocks["pose"], clocks.get("arm"), clocks.get("wrench")
        while True:
            t_next = min(wheel.next_ns, pose.next_ns, arm.next_ns if arm is not None else wheel.next_ns,
                         wrench.next_ns if wrench is not None else wheel.next_ns)
            if t_next > now_ns:
                return
            if wheel.next_ns == t_next:
                self._wheel_sample(wheel.take())
            if pose.next_ns == t_next:
                self._pose_sample(pose.take())
            if arm is not None and arm.next_ns == t_next:
                self._arm_sample(arm.take())
            if wrench is not None and wrench.next_ns == t_next:
                self._wrench_sample(wrench.take())

    def _wheel_sample(self, t_ns: int) -> None:
        t_s = self._time(t_ns)
        self.base.advance_to(t_s)
        x = self.base.state
        self.emit(topics.WHEEL_STATES, JointSample(t_ns, (x[3], x[4]), (x[5], x[6]), self.base.torque))
        braking = self.wheels.braking(t_s)
        if braking:
            self.base.apply_torque(*self.wheels.torque(t_s, (x[5], x[6])))
        if braking != self._braking:
            if braking:
                self.error(f"wheel watchdog: no torque command for {self.wheels.settings.timeout_s} s, braking")
            else:
                self.info("wheel torque commands are back: following them")
            self._braking = braking

    def _pose_sample(self, t_ns: int) -> None:
        self.base.advance_to(self._time(t_ns))
        x, y, theta = self.base.pose
        self.emit(topics.machine(topics.ODOM), PoseSample(t_ns, x, y, theta, *self.base.body_velocity))

    def _arm_sample(self, t_ns: int) -> None:
        """Clock-driven joint sample; the actuator re-evaluates its torque (hold law or command)."""
        t_s = self._time(t_ns)
        self.arm.advance_to(t_s)
        q, dq = self.arm.q, self.arm.dq
        self.emit(topics.machine(topics.JOINT_STATES), JointSample(t_ns, q, dq, self.arm.torque))
        self.arm.apply_torque(self.arm_actuator.torque(t_s, q, dq))
        state = self.arm_actuator.state(t_s)
        if state != self._arm_state and self._arm_state == ARM_RUNNING:
            self.error(f"arm watchdog: no torque command for {self.arm_actuator.settings.timeout_s} s, holding position")
        elif state == ARM_RUNNING and self._arm_state not in ("", ARM_RUNNING):
            self.info("arm torque commands are back: following them")
        if state != self._arm_state or t_ns >= self._next_arm_status_ns:
            self._next_arm_status_ns = t_ns + round(self.config.arm_plant.status_period_s * NS)
            level = OK if state == ARM_RUNNING else WARN
            self.emit(topics.ARM_HOLD_STATUS, Status(t_ns, (entry("arm", level, state, {
                "state": state, **self.refusals.summary()}),)))
        self._arm_state = state

    def _wrench_sample(self, t_ns: int) -> None:
        """The soil's reaction on the bucket tip, (11)-(12), in ``base_link`` (x forward, z up)."""
        self.arm.advance_to(self._time(t_ns))
        fx, fz = self.arm.tip_force()
        self.emit(topics.machine(topics.BUCKET_WRENCH), Wrench(t_ns, (fx, 0.0, fz)))

    # -- commands -----------------------------------------------------------------------------------
    def _refused(self, now_ns: int, cmd: TorqueCommand, n: int, authority: Authority, source: Source,
                 max_age_s: float, max_lead_s: float, what: str) -> bool:
        if not self.started:
            self.refusals(now_ns, "not_started", f"{what} before the plant started sampling")
            return True
        reason = authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"{what}: {reason}")
            return True
        if not _finite(cmd.torque, n):
            self.refusals(now_ns, "malformed", f"{what} must be {n} finite torques, got {cmd.torque!r}")
            return True
        stale = age_refusal(now_ns, cmd.stamp_ns, max_age_s, max_lead_s)
        if stale is not None:
            self.refusals(now_ns, stale[0], f"{what} {stale[1]}")
            return True
        return False

    def on_wheel_torque(self, now_ns: int, cmd: TorqueCommand, source: Source) -> None:
        """A wheel torque command (tau_R, tau_L) [N m]: applied at once (zero-order hold, saturated)."""
        self.tick(now_ns)
        b = self.config.wheel_brake
        if self._refused(now_ns, cmd, 2, self._wheel_authority, source, b.max_command_age_s, b.max_command_lead_s,
                         "wheel torque command"):
            return
        t_s = self._time(now_ns)
        self.base.advance_to(t_s)
        self.wheels.on_command(t_s, (cmd.torque[0], cmd.torque[1]))
        self.base.apply_torque(cmd.torque[0], cmd.torque[1])

    def on_arm_torque(self, now_ns: int, cmd: TorqueCommand, source: Source) -> None:
        """An arm torque command (boom, stick, bucket) [N m]: applied at once, clipped to the limits."""
        self.tick(now_ns)
        h = self.config.arm_hold
        if not self.arm_enabled or self._refused(now_ns, cmd, 3, self._arm_authority, source, h.max_command_age_s,
                                                 h.max_command_lead_s, "arm torque command"):
            return
        t_s = self._time(now_ns)
        self.arm.advance_to(t_s)
        self.arm_commands += 1
        self.arm_actuator.on_command(t_s, cmd.torque)
        self.arm.apply_torque(self.arm_actuator.torque(t_s, self.arm.q, self.arm.dq))

    def describe(self) -> str:
        s = self.config.plant
        return (f"pose every {s.pose_period_s} s, wheels every {s.wheel_period_s} s, RK4 step {s.integration_step_s} s"
                + (f", arm every {self.config.arm_plant.sample_period_s} s" if self.arm_enabled else ", no arm"))


# -- velocity loop -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class VelocityAuthority:
    """Who may send velocity commands and e-stop releases to the machine, and wheel states to the
    loop (node names)."""

    allowed_publishers: tuple[str, ...] = (names.NETWORK_EMULATOR,)
    wheel_state_publishers: tuple[str, ...] = (names.PLANT,)


@dataclass(frozen=True)
class VelocityLoopConfig:
    base: BaseParams = field(default_factory=BaseParams)
    gains: VelocityGains = field(default_factory=VelocityGains)
    loop: VelocityLoopSettings = field(default_factory=VelocityLoopSettings)
    authority: VelocityAuthority = field(default_factory=VelocityAuthority)


def base_status_entry(state: SupervisorState, setpoint: tuple[float, float], measured: tuple[float, float],
                      counts: dict[str, object]) -> Entry:
    """The machine's supervision status line; stops for an e-stop, a lost link or a refused sender are
    errors, waiting for the operator's release a warning."""
    level = ERROR if state in (SupervisorState.ESTOP, SupervisorState.COMM_LOST, SupervisorState.UNAUTHORIZED) \
        else WARN if state is SupervisorState.AWAITING_ENABLE else OK
    return entry("base", level, state.value, {
        "state": state.value, "v_ref_m_s": f"{setpoint[0]:.4f}", "w_ref_rad_s": f"{setpoint[1]:.4f}",
        "v_m_s": f"{measured[0]:.4f}", "w_rad_s": f"{measured[1]:.4f}", **counts})


class VelocityLoop(Stepper):
    """The PI loop (14)-(19) at the machine, event-driven setpoint, local 100 Hz loop, behind the
    supervisor (watchdog, e-stop, resume policy, authority) and the machine's own limits."""

    node_name = names.VELOCITY_CONTROLLER

    def __init__(self, config: VelocityLoopConfig, log: Log = no_log, restarted: bool = False) -> None:
        """``restarted``: this loop replaces one that died; under the ``operator`` resume policy the
        base stays stopped until the operator's release, as after any other stop."""
        super().__init__(log)
        self.config = config
        loop = config.loop
        self.pi = VelocityPI(config.gains, loop.torque_limit_nm)
        self.supervisor = CommandSupervisor(loop.watchdog_timeout_s, loop.resume_policy, loop.release_hold_s,
                                            needs_enable=restarted and loop.resume_policy == "operator")
        self.shaper = SetpointShaper(loop)
        self.authority = Authority.of(config.authority.allowed_publishers)
        self.wheel_authority = Authority.of(config.authority.wheel_state_publishers)
        self.clamped = 0
        self.unfollowed = 0                 # wheel samples whose applied torque was not the loop's
        self.command_age_ns: int | None = None  # the last accepted command's age at arrival: the loop's round trip
        self._sent: deque[tuple[float, float]] = deque(maxlen=3)
        self._last_sample_ns: int | None = None
        self._state = SupervisorState.WAITING
        self._next_status_ns = 0
        self.inputs = (Port(topics.WHEEL_STATES, self.on_wheels, authority=True, max_rate_hz=1000.0),
                       Port(topics.machine(topics.CMD_VEL), self.on_command, authority=True, max_rate_hz=200.0),
                       Port(topics.machine(topics.ESTOP), self.on_estop, authority=True,
                            needs_source=lambda engage: not engage))
        self.outputs = (topics.WHEEL_TORQUE_CMD, topics.BASE_STATUS)

    def on_command(self, now_ns: int, cmd: VelocityCommand, source: Source) -> None:
        """A control packet: applied (clamped to the machine's limits) unless refused."""
        if self._denied(now_ns, source, "velocity command"):
            return
        if not (math.isfinite(cmd.v) and math.isfinite(cmd.omega)):
            self.refusals(now_ns, "malformed", f"velocity command ({cmd.v!r}, {cmd.omega!r}) is not finite")
            return
        loop = self.config.loop
        stale = age_refusal(now_ns, cmd.stamp_ns, loop.max_command_age_s, loop.max_command_lead_s)
        if stale is not None:
            self.refusals(now_ns, stale[0], f"velocity command {stale[1]}")
            return
        v, omega = self.shaper.clamp(cmd.v, cmd.omega)
        if (v, omega) != (cmd.v, cmd.omega):
            self.clamped += 1
        self.command_age_ns = now_ns - cmd.stamp_ns
        self.supervisor.on_command(now_ns / NS, v, omega)

    def _denied(self, now_ns: int, source: Source, what: str) -> bool:
        reason = self.authority.refusal(source)
        if reason is not None:
            if not self.supervisor.intruders:
                self.error(f"{what} from an unauthorised sender: {reason}; stopping the base, refusing commands")
            self.supervisor.on_authority(self.authority.intruders(source))
            self.refusals(now_ns, "unauthorized", f"{what}: {reason}")
            return True
        if self.supervisor.intruders:
            self.supervisor.on_authority(())
            self.warning("the unauthorised senders are gone; the base stays stopped until released")
        return False

    def on_estop(self, now_ns: int, engage: bool, source: Source) -> None:
        """E-stop: an engage from anyone is latched at once; a release must come from an authorised
        sender and not within ``release_hold_s`` of the last engage."""
        now_s = now_ns / NS
        if engage:
            if not self.supervisor.estop_latched:
                self.error("e-stop ENGAGED: base stopped until released")
            self.supervisor.engage(now_s)
            return
        if self.supervisor.release_too_soon(now_s):
            self.refusals(now_ns, "release_too_soon", f"e-stop release within {self.supervisor.release_hold_s} s "
                                                      "of an engage; release again deliberately")
            return
        if self._denied(now_ns, source, "e-stop release"):
            return
        stopped = self.supervisor.state(now_s) in STOPPED_STATES
        if self.supervisor.release(now_s) and stopped:
            self.warning("released by the operator")

    def on_wheels(self, now_ns: int, sample: JointSample, source: Source) -> None:
        """A wheel sample: one PI period toward the shaped setpoint; torques stamped with the sample."""
        reason = self.wheel_authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"wheel state: {reason}")
            return
        if not _finite(sample.velocity, 2):
            self.refusals(now_ns, "malformed", f"wheel state needs two finite rates, got {sample.velocity!r}")
            return
        loop = self.config.loop
        dt = loop.nominal_period_s if self._last_sample_ns is None else \
            min(max((sample.stamp_ns - self._last_sample_ns) / NS, 0.0), 0.1)
        self._last_sample_ns = sample.stamp_ns
        now_s = now_ns / NS
        state = self.supervisor.state(now_s)
        if state is not self._state:
            self._report_transition(state)
        measured = body_velocity(sample.velocity[0], sample.velocity[1], self.config.base)
        following = self._following(sample.effort)
        if not following:               # the brake took over: hold the integrators, ramp again from here
            self.unfollowed += 1
            self.shaper.restart_from(*measured)
        target = self.supervisor.setpoint(now_s)
        setpoint = self.shaper.step(*target, dt, stop=state is not SupervisorState.RUNNING)
        tau = self.pi.update(*setpoint, *measured, dt, integrate=following)
        self._sent.append(tau)
        self.emit(topics.WHEEL_TORQUE_CMD, TorqueCommand(sample.stamp_ns, tau))
        if sample.stamp_ns >= self._next_status_ns or state is not self._state:
            self._next_status_ns = sample.stamp_ns + round(loop.status_period_s * NS)
            counts: dict[str, object] = {**self.refusals.summary(), "clamped": self.clamped, "unfollowed": self.unfollowed}
            if self.command_age_ns is not None:
                counts["command_age_ms"] = f"{self.command_age_ns / 1e6:.1f}"
            self.emit(topics.BASE_STATUS, Status(sample.stamp_ns, (base_status_entry(state, setpoint, measured,
                                                                                     counts),)))
        self._state = state

    def _following(self, applied: tuple[float, ...]) -> bool:
        """Whether the wheel torques the plant applied before this sample (its effort field) are one of
        the loop's last commands; a sample without efforts counts as following."""
        if len(applied) != 2 or not self._sent:
            return True
        return any(abs(applied[0] - tau[0]) <= 1e-6 and abs(applied[1] - tau[1]) <= 1e-6 for tau in self._sent)

    def _report_transition(self, state: SupervisorState) -> None:
        if state is SupervisorState.COMM_LOST:
            self.error(f"watchdog: no accepted control packet for {self.supervisor.timeout_s} s, stopping the base")
        elif state is SupervisorState.AWAITING_ENABLE:
            self.warning("the base stays stopped until the operator releases it (excavator-console release)")
        elif state is SupervisorState.RUNNING and self._state is SupervisorState.COMM_LOST:
            self.info("control packets are back: resuming (automatic resume)")
        elif state is SupervisorState.RUNNING:
            self.info("following remote commands")

    def describe(self) -> str:
        loop = self.config.loop
        return (f"watchdog {loop.watchdog_timeout_s} s, commands at most {loop.max_command_age_s} s old, resume "
                f"{loop.resume_policy}, limits {loop.max_speed_m_s} m/s {loop.max_turn_rate_rad_s} rad/s, "
                f"commands only from {sorted(self.authority.allowed)}"
                + ("; restarted: the base stays stopped until released" if self.supervisor.state(0.0)
                   is SupervisorState.AWAITING_ENABLE else ""))

