"""Shared vocabulary of the stack: topic names, QoS profiles and message conversions."""
