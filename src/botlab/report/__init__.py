"""``botlab report``: every figure and table of the lab report, regenerated in one seeded run.

Sections (one module each): acting (calibration, controller parameters, speed steps, the 1 m
square), perception (SLAM on the obstacle arena, particle-filter timing, particles around the
square, the SLAM block diagram), planning (A* driven in a maze, the six A* tests), beyond the lab
(exploration, global localization) and the benchmark tables. Each section is a list of steps;
a step runs what it needs in simulation and returns its figures (PNGs written into the output
folder) and tables, all from data made in this run. :func:`botlab.report.build.build_report` runs the steps and
writes ``index.html``; a step that fails is shown as an error on the page and the run goes on.
"""
