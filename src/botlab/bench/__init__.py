"""Benchmarks: ``botlab bench NAME --json``, one JSON schema for all.

Each benchmark module ``botlab.bench.<name>`` defines ``run(config, quick: bool) -> list[dict]``,
a list of figures made with :func:`botlab.bench.common.figure`. Register it in :data:`BENCHES`.
A benchmark that takes ``--datasets`` / ``--modes`` / ``--artifacts`` accepts them as keyword
arguments ``datasets_``, ``modes``, ``artifacts``.
"""

BENCHES: dict[str, str] = {
    "astar": "botlab.bench.astar",
    "carmen_slam": "botlab.bench.carmen_slam",
    "explore": "botlab.bench.explore",
    "mapping": "botlab.bench.mapping",
    "pf": "botlab.bench.pf",
    "pose_search": "botlab.bench.pose_search",
    "realdata": "botlab.bench.realdata",
    "sim": "botlab.bench.sim",
    "slam": "botlab.bench.slam",
}
