"""The layers of docs/architecture.md: the floor is written once (no second spelling of angle
wrapping, pose composition or the world -> cell rule outside ``botlab/geometry`` and
``botlab/maps``), imports point down, nothing imports the command line, no import cycles, and
the cores speak no LCM outside their nodes."""

from __future__ import annotations

import re
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "botlab"
FLOOR = {SRC / "geometry" / "se2.py", SRC / "maps" / "grid.py"}

# Each pattern is one way the floor's functions have been spelled out by hand.
PATTERNS = {
    "angle wrap": re.compile(r"%\s*\(?\s*2(\.0)?\s*\*\s*(math|np)\.pi|np\.mod\(\s*(np|math)\.pi\s*-"
                             r"|math\.remainder\([^)]*2(\.0)?\s*\*\s*math\.pi|def wrap"),
    "pose composition": re.compile(r"c\s*\*\s*\w+\[0\]\s*-\s*s\s*\*\s*\w+\[1\]"),
    "world to cell": re.compile(r"def (world_to_cell|cell_to_world)\b(?!.*\n\s+\"\"\".*\n\s+return world_to_cell)"),
    "truncating cell": re.compile(r"int\(\(\s*\w+\s*-\s*(self\.)?(origin_x|origin_y|ox|oy)\)\s*\*"),
}


def _offences() -> list[str]:
    found = []
    for path in sorted(SRC.rglob("*.py")):
        if path in FLOOR:
            continue
        text = path.read_text()
        for name, pattern in PATTERNS.items():
            for m in pattern.finditer(text):
                line = text.count("\n", 0, m.start()) + 1
                found.append(f"{path.relative_to(SRC)}:{line}: {name}: {m.group(0)!r}")
    return found


def test_the_floor_has_no_second_implementation():
    # grid types keep world_to_cell / cell_to_world methods that delegate to botlab.maps.grid
    delegating = re.compile(r"def (world_to_cell|cell_to_world)\(self[^\n]*\n(\s+\"\"\"[^\n]*\n([^\n]*\n)*?)?"
                            r"\s+return (world_to_cell|cell_to_world)\(")
    offences = [o for o in _offences() if "world to cell" not in o]
    for path in sorted(SRC.rglob("*.py")):
        if path in FLOOR:
            continue
        text = path.read_text()
        defs = len(re.findall(r"def (world_to_cell|cell_to_world)\(", text))
        assert defs == len(delegating.findall(text)), f"{path}: a world/cell conversion of its own"
    assert offences == []


def test_the_patterns_catch_what_they_are_for():
    samples = {
        "angle wrap": ["t = math.pi - (math.pi - t) % (2.0 * math.pi)", "np.pi - np.mod(np.pi - a, 2 * np.pi)",
                       "math.remainder(a - b, 2 * math.pi)"],
        "pose composition": ["a[0] + c * b[0] - s * b[1]"],
        "truncating cell": ["int((x - self.origin_x) * cpm)"],
    }
    for name, lines in samples.items():
        for line in lines:
            assert PATTERNS[name].search(line), (name, line)


def _imports(path: Path) -> set[str]:
    """Every botlab module that ``path`` imports, at any depth of the file."""
    import ast

    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n == "botlab" or n.startswith("botlab.")}


def _package(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def test_nothing_imports_the_command_line():
    for path in sorted(SRC.rglob("*.py")):
        if _package(path) in ("cli", "__main__"):
            continue
        assert not any(m == "botlab.cli" or m.startswith("botlab.cli.") for m in _imports(path)), path


def test_the_floor_imports_only_the_floor():
    floor = {"geometry", "maps", "errors", "fileio"}
    for pkg in ("geometry", "maps"):
        for path in sorted((SRC / pkg).rglob("*.py")):
            above = {m.split(".")[1] for m in _imports(path) if m.count(".") >= 1} - floor
            assert not above, f"{path.relative_to(SRC)} imports {sorted(above)}"


# What each package may import (docs/architecture.md): arrows point down only.
FLOOR_PACKAGES = {"errors", "fileio", "progress", "config", "geometry", "maps"}
ALLOWED = {
    "errors": set(), "fileio": {"errors"}, "progress": set(), "config": {"errors"},
    "geometry": set(), "maps": {"errors", "fileio"},
    "messages": {"geometry"},
    "runtime": {"config", "errors", "fileio"},
    "control": FLOOR_PACKAGES | {"messages", "runtime"},
    "planning": FLOOR_PACKAGES | {"messages", "runtime"},
    "slam": FLOOR_PACKAGES | {"messages", "runtime", "control"},
    "sim": FLOOR_PACKAGES | {"messages", "runtime", "control"},
    "missions": FLOOR_PACKAGES | {"messages", "runtime", "control", "planning", "slam", "sim"},
    "bridges": FLOOR_PACKAGES | {"messages", "runtime", "control", "sim"},
    "gui": FLOOR_PACKAGES | {"messages", "runtime", "planning"},
    "bench": FLOOR_PACKAGES | {"messages", "runtime", "control", "planning", "slam", "sim", "missions", "bridges"},
    "report": FLOOR_PACKAGES | {"messages", "runtime", "control", "planning", "slam", "sim", "missions",
                                "bridges", "bench"},
}


def test_every_import_points_down():
    wrong = []
    for path in sorted(SRC.rglob("*.py")):
        pkg = _package(path)
        if pkg in ("cli", "__main__", "__init__"):
            continue
        assert pkg in ALLOWED, f"{pkg}: a new package needs its place in ALLOWED and docs/architecture.md"
        for m in _imports(path):
            target = m.split(".")[1] if "." in m else None
            if target and target != pkg and target not in ALLOWED[pkg]:
                wrong.append(f"{path.relative_to(SRC)} imports {m}")
    assert wrong == []


# The cores (control, sim, slam, planning outside their *_node.py modules) speak no LCM: they
# import neither mbot_lcm_msgs nor botlab.messages' channels or the functions that make or read
# its types; only these conversions between arrays may they use (docs/architecture.md).
CORE_PACKAGES = ("control", "sim", "slam", "planning")
# What the cores may take from botlab.messages: the lidar angle conventions and the decoded scan
# (a record of arrays; the nodes decode it, the cores never see a message).
ARRAY_CONVERSIONS = {"lidar_ccw_angles", "lidar_cw_angles", "LidarScan"}


def _lcm_uses(source: str) -> set[str]:
    """What ``source`` takes from the LCM side: mbot_lcm_msgs, or from botlab.messages anything
    but ARRAY_CONVERSIONS (the module itself, channels, message builders and readers)."""
    import ast

    uses = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            uses.update(a.name for a in node.names
                        if a.name.split(".")[0] == "mbot_lcm_msgs" or a.name.startswith("botlab.messages"))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] == "mbot_lcm_msgs" or node.module.startswith("botlab.messages."):
                uses.add(node.module)
            elif node.module == "botlab.messages":
                uses.update(f"botlab.messages.{a.name}" for a in node.names if a.name not in ARRAY_CONVERSIONS)
            elif node.module == "botlab":
                uses.update(f"botlab.{a.name}" for a in node.names if a.name == "messages")
    return uses


def test_only_the_nodes_of_the_cores_speak_lcm():
    found = {}
    for pkg in CORE_PACKAGES:
        for path in sorted((SRC / pkg).rglob("*.py")):
            uses = _lcm_uses(path.read_text())
            if uses and not path.stem.endswith("_node"):
                found[str(path.relative_to(SRC))] = sorted(uses)
    assert found == {}, found


def test_the_lcm_check_catches_what_it_is_for():
    assert _lcm_uses("import mbot_lcm_msgs as msgs") == {"mbot_lcm_msgs"}
    assert _lcm_uses("from mbot_lcm_msgs import pose_xyt_t") == {"mbot_lcm_msgs"}
    assert _lcm_uses("from botlab.messages import channels, lidar_ccw_angles") == {"botlab.messages.channels"}
    assert _lcm_uses("from botlab.messages import path_message") == {"botlab.messages.path_message"}
    assert _lcm_uses("from botlab.messages.channels import LIDAR") == {"botlab.messages.channels"}
    assert _lcm_uses("from botlab import messages") == {"botlab.messages"}
    assert _lcm_uses("def f():\n    import botlab.messages") == {"botlab.messages"}
    assert _lcm_uses("from botlab.messages import lidar_cw_angles") == set()


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def test_no_module_import_cycles():
    import ast

    modules = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.parse(path.read_text()).body:   # module level: what runs at import
            targets = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            deps.update(t for t in targets if t in modules and t != name)
        graph[name] = deps
    # a package's __init__ importing its own modules is no cycle of concern; a module importing
    # its package's __init__ back is what we look for, with everything else
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for d in graph[n]:
            if state.get(d) == 1:
                cycle = stack[stack.index(d):] + [d]
                if not all(c == d or c.startswith(d + ".") for c in cycle):
                    raise AssertionError("import cycle: " + " -> ".join(cycle))
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
