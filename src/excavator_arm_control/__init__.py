"""Arm control: computed-torque and robust control of the boom/stick/bucket arm (paper section III.B)."""
