"""Missions: the whole stack assembled (exploration, global localization, SLAM on a log, injected faults)."""
