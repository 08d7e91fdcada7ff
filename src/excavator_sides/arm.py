"""The arm controller, at the machine or at the remote side: one torque command per joint sample.

CTC (23) or the robust law (24)-(35) tracks operator goals (quintic segments between key poses,
from the measured pose); between goals it holds the last reference, which keeps the machine's
arm watchdog fed while the controller is alive. Goals are checked here, where they are applied:
sender, shape, finiteness, joint limits and duration; a refused goal is reported on the arm
status topic with the reason. Jog requests from the consoles (held joint rates) move the
reference directly (:meth:`~excavator_arm_control.tracking.ArmTracking.jog`), checked the same
way: sender, three finite rates, age.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from excavator_arm_control.computed_torque import CtcGains
from excavator_arm_control.laws import LAWS, make_law
from excavator_arm_control.robust import RobustGains
from excavator_arm_control.tracking import ArmTracking, GoalState, JogSettings
from excavator_arm_control.trajectory import ArmTrajectoryError, JointLimits
from excavator_common import names, topics
from excavator_common.guards import Authority, Log, SampleAcceptance, Source, age_refusal, no_log
from excavator_common.params import require_choice, require_positive
from excavator_common.values import NS, OK, WARN, ArmGoal, ArmJog, JointSample, Status, TorqueCommand, entry
from excavator_plant.arm_model import ArmParams
from excavator_sides.stepper import Port, Stepper


@dataclass(frozen=True)
class GoalAcceptance:
    """Who may send arm goals and joint samples, and how long a goal may last."""

    goal_publishers: tuple[str, ...] = (names.OPERATOR_CONSOLE, names.WEB_CONSOLE, names.NETWORK_EMULATOR)
    sample_publishers: tuple[str, ...] = (names.PLANT, names.NETWORK_EMULATOR)
    max_duration_s: float = 600.0

    def __post_init__(self) -> None:
        require_positive(self, "max_duration_s")


@dataclass(frozen=True)
class ArmControllerConfig:
    controller: str = "rc"               # 'ctc' (23) or 'rc' (24)-(35)
    placement: str = "remote"            # 'remote' or 'machine'
    reference_time: str = "stamp"        # evaluate the reference at the sample's stamp, or 'arrival'
    arm: ArmParams = field(default_factory=ArmParams)
    ctc: CtcGains = field(default_factory=CtcGains)
    rc: RobustGains = field(default_factory=RobustGains)
    joint_limits: JointLimits = field(default_factory=JointLimits)
    samples: SampleAcceptance = field(default_factory=SampleAcceptance)
    goals: GoalAcceptance = field(default_factory=GoalAcceptance)
    jog: JogSettings = field(default_factory=JogSettings)

    def __post_init__(self) -> None:
        require_choice(self, "controller", LAWS)
        require_choice(self, "placement", ("remote", "machine"))
        require_choice(self, "reference_time", ("stamp", "arrival"))


class ArmController(Stepper):
    """Event-driven arm tracking on the joint samples of its side (``placement``)."""

    node_name = names.ARM_CONTROLLER

    def __init__(self, config: ArmControllerConfig, log: Log = no_log, started_ns: int = 0) -> None:
        super().__init__(log)
        self.config = config
        law = make_law(config.controller, config.arm, config.ctc, config.rc)
        self.tracking = ArmTracking(law, config.joint_limits, config.reference_time,  # type: ignore[arg-type]
                                    jog=config.jog)
        self.goal_authority = Authority.of(config.goals.goal_publishers)
        self.sample_authority = Authority.of(config.goals.sample_publishers)
        self.started_ns = started_ns
        self.goal_stamp_ns = 0
        self._pending: ArmGoal | None = None
        self._next_status_ns = 0
        side = config.placement
        self.cmd_topic = topics.side(topics.ARM_TORQUE_CMD, side)
        self.ref_topic = topics.side(topics.ARM_REFERENCE, side)
        self.status_topic = topics.side(topics.ARM_STATUS, side)
        self.inputs = (Port(topics.side(topics.JOINT_STATES, side), self.on_joint_sample, authority=True,
                            max_rate_hz=1000.0),
                       Port(topics.side(topics.ARM_GOAL, side), self.on_goal, authority=True, max_rate_hz=20.0),
                       Port(topics.side(topics.ARM_JOG, side), self.on_jog, authority=True, max_rate_hz=100.0))
        self.outputs = (self.cmd_topic, self.ref_topic, self.status_topic)

    def status(self, now_ns: int) -> Status:
        st = self.tracking.status
        return Status(now_ns, (entry("arm", WARN if st.state is GoalState.REFUSED else OK, st.message or st.state.value,
                                     {"goal_id": st.goal_id, "goal_stamp_ns": self.goal_stamp_ns,
                                      "state": st.state.value, "progress": f"{st.progress:.3f}",
                                      "max_joint_error_rad": f"{st.max_joint_error_rad:.5f}",
                                      "jogging": int(self.tracking.jogging),
                                      **self.refusals.summary()}),))

    def start(self, now_ns: int) -> None:
        """Announce the controller (its latched status tells the console it is up)."""
        self.emit(self.status_topic, self.status(now_ns))

    def on_goal(self, now_ns: int, goal: ArmGoal, source: Source) -> None:
        """An operator goal: key poses (seconds from the start, q); refused with a reason, or started."""
        reason = self.goal_authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"arm goal: {reason}")
            return
        if goal.stamp_ns < self.started_ns:
            self.warning("ignoring an arm goal sent before this controller started; send it again to run it")
            return
        if self.tracking.q is None:
            self._pending = goal
            return
        self._start_goal(now_ns, goal)

    def on_jog(self, now_ns: int, jog: ArmJog, source: Source) -> None:
        """A console's held joint rates; a moving jog ends a running goal."""
        reason = self.goal_authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"arm jog: {reason}")
            return
        if len(jog.rates) != 3 or not all(math.isfinite(r) for r in jog.rates):
            self.refusals(now_ns, "malformed", f"arm jog needs 3 finite joint rates, got {jog.rates!r}")
            return
        stale = age_refusal(now_ns, jog.stamp_ns, self.config.jog.max_age_s, self.config.samples.max_lead_s)
        if stale is not None:
            self.refusals(now_ns, stale[0], f"arm jog {stale[1]}")
            return
        was = (self.tracking.jogging, self.tracking.status.state)
        self.tracking.jog(now_ns / NS, jog.rates)
        if (self.tracking.jogging, self.tracking.status.state) != was:
            self.info("jogging" if self.tracking.jogging else "jog ended")
            self.emit(self.status_topic, self.status(now_ns))

    def _start_goal(self, now_ns: int, goal: ArmGoal) -> None:
        self.goal_stamp_ns = goal.stamp_ns
        try:
            if not goal.key_poses:
                raise ArmTrajectoryError("an arm goal needs at least one key pose")
            duration = goal.key_poses[-1][0]
            if not (math.isfinite(duration) and duration <= self.config.goals.max_duration_s):
                raise ArmTrajectoryError(f"the goal lasts {duration!r} s, more than the "
                                         f"{self.config.goals.max_duration_s} s accepted")
            trajectory = self.tracking.start_goal(now_ns / NS, goal.key_poses)
        except ArmTrajectoryError as exc:
            self.error(f"arm goal refused: {exc}")
            self.tracking.refuse(str(exc))
        else:
            self.info(f"arm goal {self.tracking.status.goal_id}: {len(goal.key_poses)} key poses over "
                      f"{trajectory.duration_s:.1f} s")
        self.emit(self.status_topic, self.status(now_ns))

    def on_joint_sample(self, now_ns: int, sample: JointSample, source: Source) -> None:
        """A joint sample: the torque command answering it (stamped with it) and its reference."""
        reason = self.sample_authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"joint state: {reason}")
            return
        q, dq = sample.position, sample.velocity
        if len(q) != 3 or len(dq) != 3 or not all(math.isfinite(v) for v in q + dq):
            self.refusals(now_ns, "malformed", f"joint state needs 3 finite positions and velocities, got {q!r}, {dq!r}")
            return
        s = self.config.samples
        stale = age_refusal(now_ns, sample.stamp_ns, s.max_age_s, s.max_lead_s)
        if stale is not None:
            self.refusals(now_ns, stale[0], f"joint state {stale[1]}; are the clocks of the two sides synchronised?")
            return
        if self._pending is not None:
            self.tracking.q = q
            self._start_goal(now_ns, self._pending)
            self._pending = None
        before = self.tracking.status.state, self.tracking.jogging
        tau, ref = self.tracking.on_state(sample.stamp_ns / NS, q, dq, now_ns / NS)
        self.emit(self.cmd_topic, TorqueCommand(sample.stamp_ns, tau))
        self.emit(self.ref_topic, JointSample(sample.stamp_ns, ref.q, ref.dq, ()))
        state = self.tracking.status.state
        changed = (state, self.tracking.jogging) != before
        # Every 0.5 s in every state, not only on a change: a status lost on the way (the link
        # drops packets) is repaired by the next one, so a console never waits for a lost "done".
        if changed or now_ns >= self._next_status_ns:
            self._next_status_ns = now_ns + NS // 2
            self.emit(self.status_topic, self.status(now_ns))
        if changed and state is GoalState.DONE:
            self.info(f"arm goal {self.tracking.status.goal_id} done")

    def describe(self) -> str:
        c = self.config
        return f"{c.controller.upper()} at the {c.placement} side, reference at the sample {c.reference_time}"
