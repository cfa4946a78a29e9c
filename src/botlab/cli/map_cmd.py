"""``botlab map convert`` and ``botlab map show``."""

from __future__ import annotations

import argparse
from pathlib import Path


from botlab.cli.common import add_json, emit
from botlab.fileio import check_outputs
from botlab.maps.files import load_grid, save_grid


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("map", help="convert and show occupancy-grid map files")
    msub = p.add_subparsers(dest="map_command", metavar="ACTION", required=True)
    c = msub.add_parser("convert", help="convert between .map, ROS .yaml/.pgm and .png",
                        description="Convert a map file; formats are chosen by extension "
                                    "(.map, .yaml with a .pgm beside it, .png, .pgm).")
    c.add_argument("input", metavar="IN")
    c.add_argument("output", metavar="OUT")
    add_json(c)
    c.set_defaults(func=convert)
    s = msub.add_parser("show", help="summarise a map and draw it as a PNG")
    s.add_argument("file", metavar="FILE")
    s.add_argument("--png", metavar="OUT", help="write a picture of the map (cropped to its known cells, "
                                                "axes in metres, a scale bar)")
    add_json(s)
    s.set_defaults(func=show)


def _summary(grid, path) -> dict:
    return {
        "file": str(path), "width": grid.width, "height": grid.height,
        "meters_per_cell": grid.meters_per_cell, "origin": [grid.origin_x, grid.origin_y],
        "occupied_cells": int(grid.occupied().sum()), "free_cells": int(grid.free().sum()),
        "unknown_cells": int(grid.unknown().sum()),
    }


def convert(args: argparse.Namespace) -> int:
    out = Path(args.output)
    # a .yaml output writes its .pgm beside it
    sibling = out.with_suffix(".pgm") if out.suffix.lower() in (".yaml", ".yml") else None
    check_outputs({"OUT": out, "OUT's image": sibling}, (args.input,))
    grid = load_grid(args.input)
    written = save_grid(grid, args.output)
    emit(args, {**_summary(grid, args.input), "written": [str(p) for p in written]},
         lambda r: f"wrote {', '.join(r['written'])} ({r['width']} x {r['height']} cells)")
    return 0


def show(args: argparse.Namespace) -> int:
    check_outputs({"--png": args.png}, (args.file,))
    grid = load_grid(args.file)
    result = _summary(grid, args.file)
    if args.png:
        from botlab.maps.picture import map_picture

        result["png"] = str(map_picture(grid, args.png, Path(args.file).name))
    emit(args, result, lambda r: (
        f"{r['file']}: {r['width']} x {r['height']} cells of {r['meters_per_cell']:g} m, origin "
        f"({r['origin'][0]:g}, {r['origin'][1]:g}); occupied {r['occupied_cells']}, free "
        f"{r['free_cells']}, unknown {r['unknown_cells']}" + (f"; picture {r['png']}" if args.png else "")))
    return 0
