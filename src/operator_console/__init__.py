"""Operator console: waypoint missions and e-stop, sent to the remote side."""
