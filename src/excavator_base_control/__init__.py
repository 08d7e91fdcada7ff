"""Base control: the machine-side velocity PI loop and the remote backstepping position controller."""
