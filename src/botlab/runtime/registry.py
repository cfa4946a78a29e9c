"""Nodes that ``botlab node NAME`` can start, each one per process in real time.

Each entry names a factory ``f(config) -> Node`` as ``"module:attribute"``; it is imported only
when started, so a node's dependencies load only in its own process.
"""

from __future__ import annotations

import importlib

from botlab.config import Config
from botlab.errors import BotlabError
from botlab.runtime.node import Node

NODES: dict[str, str] = {
    "motion_controller": "botlab.control.motion_controller_node:MotionControllerNode",
    "sim": "botlab.sim.sim_node:SimNode",
    "slam": "botlab.slam.slam_node:SlamNode",
    "exploration": "botlab.planning.exploration_node:ExplorationNode",
    "motion_planner": "botlab.planning.motion_planner_node:MotionPlannerNode",
}


def create(name: str, config: Config) -> Node:
    if name not in NODES:
        raise BotlabError(f"unknown node {name!r}; known: {', '.join(sorted(NODES)) or 'none'}")
    module, attr = NODES[name].split(":")
    return getattr(importlib.import_module(module), attr)(config)
