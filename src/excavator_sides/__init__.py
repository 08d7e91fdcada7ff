"""The machine side and the remote side as plain steppers: every rule of the command path, once.

Each stepper takes time and input values and returns output values, with no ROS: the nodes adapt
one stepper each to topics, the batch runner drives the same steppers on a discrete-event clock.
"""
