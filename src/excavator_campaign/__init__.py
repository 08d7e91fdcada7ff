"""Experiment campaigns: sweeps of batch runs over parameters, on a process pool or a Ray cluster."""
