"""Runtimes: the bus, the node base, the lockstep and real-time runners, logs and replay."""
