"""Every topic name of the stack, its type and its size limit, in one place.

Topics that cross the wireless link exist twice: once under the machine-side namespace and once
under the remote-side namespace. Only the network emulator connects the two, so a bag that
records both sides shows exactly which packets the network delayed or dropped.
"""

from __future__ import annotations

MACHINE_NS = "/machine"
REMOTE_NS = "/remote"

# Relative names of the topics that cross the link, by direction.
ODOM = "odom"                      # nav_msgs/Odometry, clock-driven base pose samples (20 Hz)
JOINT_STATES = "joint_states"      # sensor_msgs/JointState, clock-driven arm samples (100 Hz)
ARM_STATUS = "arm_status"          # diagnostic_msgs/DiagnosticArray, arm controller status (latched)
BASE_STATUS_NAME = "base_status"   # diagnostic_msgs/DiagnosticArray, the machine's supervision state
CMD_VEL = "cmd_vel"                # geometry_msgs/TwistStamped, backstepping output (u1, u2)
ESTOP = "estop"                    # std_msgs/Bool, True engages, False releases the latch
ARM_TORQUE_CMD = "arm_torque_cmd"  # sensor_msgs/JointState (effort), the arm controller's output
ARM_GOAL = "arm_goal"              # trajectory_msgs/JointTrajectory, operator goal (latched)
ARM_JOG = "arm_jog"                # sensor_msgs/JointState (velocity), operator's held jog keys
ARM_REFERENCE = "arm_reference"    # sensor_msgs/JointState, the reference of each arm command
BUCKET_WRENCH = "bucket_wrench"    # geometry_msgs/WrenchStamped, the soil's force on the bucket tip (20 Hz)
CAMERA_IMAGE = "camera/image_raw/compressed"   # sensor_msgs/CompressedImage (JPEG), the cab camera (10 Hz)
CAMERA_INFO = "camera/camera_info"             # sensor_msgs/CameraInfo, with every frame
MISSION_NAME = "mission"           # nav_msgs/Path, the operator's waypoints (latched; the camera shows them)
CAMERA_FEEDBACK = "camera/receiver_report"     # diagnostic_msgs/DiagnosticArray, what the remote side received
UPLINK = (ODOM, JOINT_STATES, ARM_STATUS, BASE_STATUS_NAME, BUCKET_WRENCH, CAMERA_IMAGE, CAMERA_INFO)
DOWNLINK = (CMD_VEL, ESTOP, ARM_TORQUE_CMD, ARM_GOAL, ARM_JOG, MISSION_NAME, CAMERA_FEEDBACK)

# Machine-local topics.
WHEEL_STATES = f"{MACHINE_NS}/wheel_states"          # sensor_msgs/JointState, 100 Hz
WHEEL_TORQUE_CMD = f"{MACHINE_NS}/wheel_torque_cmd"  # sensor_msgs/JointState (effort)
BASE_STATUS = f"{MACHINE_NS}/{BASE_STATUS_NAME}"      # diagnostic_msgs/DiagnosticArray (also sent up the link)
ARM_HOLD_STATUS = f"{MACHINE_NS}/arm_hold_status"    # diagnostic_msgs/DiagnosticArray
CAMERA_STATUS = f"{MACHINE_NS}/camera_status"        # diagnostic_msgs/DiagnosticArray, frames and their cost

# Remote-local topics.
MISSION = f"{REMOTE_NS}/{MISSION_NAME}"              # nav_msgs/Path, operator waypoints (latched)
DRIVE = f"{REMOTE_NS}/drive"                         # geometry_msgs/TwistStamped, live driving (deadman)
MISSION_STATUS = f"{REMOTE_NS}/mission_status"       # diagnostic_msgs/DiagnosticArray
BASE_REFERENCE = f"{REMOTE_NS}/base_reference"       # nav_msgs/Odometry, reference used per command
PLANNED_PATH = f"{REMOTE_NS}/planned_path"           # nav_msgs/Path, the timed trajectory

NETWORK_STATISTICS = "/network/statistics"           # diagnostic_msgs/DiagnosticArray
DIAGNOSTICS = "/diagnostics"                         # diagnostic_msgs/DiagnosticArray, every node's status

# Visualisation (Foxglove, RViz): the model, the transforms and markers of the scene.
ROBOT_DESCRIPTION = "/robot_description"             # std_msgs/String, URDF (latched)
TF = "/tf"                                           # tf2_msgs/TFMessage
TF_STATIC = "/tf_static"                             # tf2_msgs/TFMessage (latched)
SCENE_MARKERS = "/remote/scene_markers"              # visualization_msgs/MarkerArray

WHEEL_JOINTS = ("right_wheel_joint", "left_wheel_joint")
ARM_JOINTS = ("boom_joint", "stick_joint", "bucket_joint")

ODOMETRY = "nav_msgs/msg/Odometry"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
BOOL = "std_msgs/msg/Bool"
STRING = "std_msgs/msg/String"
JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
PATH = "nav_msgs/msg/Path"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"

_LINK_TYPES = {ODOM: ODOMETRY, CMD_VEL: TWIST_STAMPED, ESTOP: BOOL, JOINT_STATES: JOINT_STATE,
               ARM_TORQUE_CMD: JOINT_STATE, ARM_GOAL: JOINT_TRAJECTORY, ARM_JOG: JOINT_STATE,
               ARM_STATUS: DIAGNOSTIC_ARRAY, ARM_REFERENCE: JOINT_STATE, BASE_STATUS_NAME: DIAGNOSTIC_ARRAY,
               BUCKET_WRENCH: WRENCH_STAMPED, CAMERA_IMAGE: COMPRESSED_IMAGE, CAMERA_INFO: CAMERA_INFO_TYPE,
               MISSION_NAME: PATH, CAMERA_FEEDBACK: DIAGNOSTIC_ARRAY}
KNOWN_TYPES: dict[str, str] = {
    **{f"{ns}/{name}": t for name, t in _LINK_TYPES.items() for ns in (MACHINE_NS, REMOTE_NS)},
    WHEEL_STATES: JOINT_STATE, WHEEL_TORQUE_CMD: JOINT_STATE, ARM_HOLD_STATUS: DIAGNOSTIC_ARRAY,
    CAMERA_STATUS: DIAGNOSTIC_ARRAY,
    DRIVE: TWIST_STAMPED, MISSION_STATUS: DIAGNOSTIC_ARRAY, BASE_REFERENCE: ODOMETRY,
    PLANNED_PATH: PATH, NETWORK_STATISTICS: DIAGNOSTIC_ARRAY, DIAGNOSTICS: DIAGNOSTIC_ARRAY,
    ROBOT_DESCRIPTION: STRING, TF: TF_MESSAGE, TF_STATIC: TF_MESSAGE, SCENE_MARKERS: MARKER_ARRAY,
}
"""Type of every topic the stack publishes (the recorder subscribes to these from the start)."""
LATCHED_TOPICS = frozenset({MISSION_STATUS, PLANNED_PATH, ROBOT_DESCRIPTION, TF_STATIC, SCENE_MARKERS,
                            *(f"{ns}/{n}" for ns in (MACHINE_NS, REMOTE_NS) for n in (ARM_GOAL, ARM_STATUS, MISSION_NAME))})

# The largest message a receiver accepts, by type [bytes]; larger ones are dropped before they are
# decoded. The stack's own messages are far below these (a 3-joint JointState is under 200 bytes).
MAX_BYTES = {ODOMETRY: 4096, TWIST_STAMPED: 1024, BOOL: 64, STRING: 1 << 20, JOINT_STATE: 4096,
             JOINT_TRAJECTORY: 1 << 18, DIAGNOSTIC_ARRAY: 1 << 16, PATH: 1 << 20, TF_MESSAGE: 1 << 16,
             MARKER_ARRAY: 1 << 22, WRENCH_STAMPED: 1024, COMPRESSED_IMAGE: (1 << 21) + 1024, CAMERA_INFO_TYPE: 4096}


def machine(name: str) -> str:
    """Machine-side full name of a link topic."""
    return f"{MACHINE_NS}/{name}"


def remote(name: str) -> str:
    """Remote-side full name of a link topic."""
    return f"{REMOTE_NS}/{name}"


def side(name: str, placement: str) -> str:
    """Full name of a link topic on the ``machine`` or ``remote`` side."""
    return machine(name) if placement == "machine" else remote(name)
