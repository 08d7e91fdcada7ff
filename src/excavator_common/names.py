"""Node names: the parameter-file sections and the ROS node names of the stack."""

PLANT = "excavator_plant"
VELOCITY_CONTROLLER = "velocity_controller"
POSITION_CONTROLLER = "position_controller"
NETWORK_EMULATOR = "network_emulator"
OPERATOR_CONSOLE = "operator_console"
RECORDER = "recorder"
