"""Deterministic batch runner: the stack's cores on one discrete-event clock, faster than real time."""
