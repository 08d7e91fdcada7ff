"""Every topic name of the stack, in one place.

Topics that cross the wireless link exist twice: once under the machine-side namespace and once
under the remote-side namespace. Only the network emulator connects the two, so a bag that
records both sides shows exactly which packets the network delayed or dropped.
"""

from __future__ import annotations

MACHINE_NS = "/machine"
REMOTE_NS = "/remote"

# Relative names of the topics that cross the link, by direction.
ODOM = "odom"              # nav_msgs/Odometry, clock-driven base pose samples
CMD_VEL = "cmd_vel"        # geometry_msgs/TwistStamped, backstepping output (u1, u2)
ESTOP = "estop"            # std_msgs/Bool, True engages, False releases the latch
JOINT_STATES = "joint_states"      # sensor_msgs/JointState, clock-driven arm samples (10 ms)
ARM_TORQUE_CMD = "arm_torque_cmd"  # sensor_msgs/JointState (effort), the arm controller's output
ARM_GOAL = "arm_goal"              # trajectory_msgs/JointTrajectory, operator goal (latched)
ARM_STATUS = "arm_status"          # diagnostic_msgs/DiagnosticArray, arm controller status (latched)
ARM_REFERENCE = "arm_reference"    # sensor_msgs/JointState, the reference of each command
BASE_STATUS_NAME = "base_status"   # diagnostic_msgs/DiagnosticArray, the machine's supervision state
UPLINK = (ODOM, JOINT_STATES, ARM_STATUS, BASE_STATUS_NAME)
DOWNLINK = (CMD_VEL, ESTOP, ARM_TORQUE_CMD, ARM_GOAL)

# Machine-local topics.
WHEEL_STATES = f"{MACHINE_NS}/wheel_states"          # sensor_msgs/JointState, 100 Hz
WHEEL_TORQUE_CMD = f"{MACHINE_NS}/wheel_torque_cmd"  # sensor_msgs/JointState (effort)
BASE_STATUS = f"{MACHINE_NS}/{BASE_STATUS_NAME}"      # diagnostic_msgs/DiagnosticArray (also sent up the link)

# Remote-local topics.
MISSION = f"{REMOTE_NS}/mission"                     # nav_msgs/Path, operator waypoints (latched)
MISSION_STATUS = f"{REMOTE_NS}/mission_status"       # diagnostic_msgs/DiagnosticArray
BASE_REFERENCE = f"{REMOTE_NS}/base_reference"       # nav_msgs/Odometry, reference used per command
PLANNED_PATH = f"{REMOTE_NS}/planned_path"           # nav_msgs/Path, the timed trajectory

ARM_HOLD_STATUS = f"{MACHINE_NS}/arm_hold_status"    # diagnostic_msgs/DiagnosticArray

NETWORK_STATISTICS = "/network/statistics"           # diagnostic_msgs/DiagnosticArray

WHEEL_JOINTS = ("right_wheel_joint", "left_wheel_joint")
ARM_JOINTS = ("boom_joint", "stick_joint", "bucket_joint")

_LINK_TYPES = {ODOM: "nav_msgs/msg/Odometry", CMD_VEL: "geometry_msgs/msg/TwistStamped",
               ESTOP: "std_msgs/msg/Bool", JOINT_STATES: "sensor_msgs/msg/JointState",
               ARM_TORQUE_CMD: "sensor_msgs/msg/JointState", ARM_GOAL: "trajectory_msgs/msg/JointTrajectory",
               ARM_STATUS: "diagnostic_msgs/msg/DiagnosticArray", ARM_REFERENCE: "sensor_msgs/msg/JointState",
               BASE_STATUS_NAME: "diagnostic_msgs/msg/DiagnosticArray"}
KNOWN_TYPES: dict[str, str] = {
    **{f"{ns}/{name}": t for name, t in _LINK_TYPES.items() for ns in (MACHINE_NS, REMOTE_NS)},
    WHEEL_STATES: "sensor_msgs/msg/JointState",
    WHEEL_TORQUE_CMD: "sensor_msgs/msg/JointState",
    MISSION: "nav_msgs/msg/Path",
    MISSION_STATUS: "diagnostic_msgs/msg/DiagnosticArray",
    BASE_REFERENCE: "nav_msgs/msg/Odometry",
    PLANNED_PATH: "nav_msgs/msg/Path",
    NETWORK_STATISTICS: "diagnostic_msgs/msg/DiagnosticArray",
    ARM_HOLD_STATUS: "diagnostic_msgs/msg/DiagnosticArray",
}
"""Type of every topic the stack publishes (the recorder subscribes to these from the start)."""
LATCHED_TOPICS = frozenset({MISSION, MISSION_STATUS, PLANNED_PATH,
                            *(f"{ns}/{n}" for ns in (MACHINE_NS, REMOTE_NS) for n in (ARM_GOAL, ARM_STATUS))})


def machine(name: str) -> str:
    """Machine-side full name of a link topic."""
    return f"{MACHINE_NS}/{name}"


def remote(name: str) -> str:
    """Remote-side full name of a link topic."""
    return f"{REMOTE_NS}/{name}"
