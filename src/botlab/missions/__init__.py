"""Missions: the whole stack assembled in simulated time (exploration, global localization)."""
