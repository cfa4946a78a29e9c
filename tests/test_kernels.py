"""Compiled kernels take named records, not long argument lists: no Numba kernel of the package
has more than ``MAX_PARAMETERS`` parameters (two swapped floats in a list of twenty compile
silently)."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path

from numba.core.registry import CPUDispatcher
from numba.np.ufunc.dufunc import DUFunc
from numba.np.ufunc.gufunc import GUFunc

import botlab

MAX_PARAMETERS = 8
SRC = Path(botlab.__file__).resolve().parent
DECORATORS = {"njit", "jit", "vectorize", "guvectorize"}


def _modules() -> list:
    names = [m.name for m in pkgutil.walk_packages(botlab.__path__, "botlab.")
             if not m.name.endswith("__main__")]  # __main__ runs the command line
    return [importlib.import_module(n) for n in names]


def _py_func(value):
    """The Python function a Numba kernel was compiled from, or None for anything else."""
    if isinstance(value, CPUDispatcher):
        return value.py_func
    if isinstance(value, (DUFunc, GUFunc)):
        return value._dispatcher.py_func
    return None


def _kernels() -> dict[str, inspect.Signature]:
    """Every kernel bound in a module of the package, by module and name, with its signature."""
    found = {}
    for module in _modules():
        for value in vars(module).values():
            py = _py_func(value)
            if py is not None and py.__module__.startswith("botlab."):
                found[f"{py.__module__}.{py.__qualname__}"] = inspect.signature(py)
    return found


def _decorated_in_source() -> set[str]:
    """The functions of ``src/botlab`` that a Numba decorator compiles (``@njit``,
    ``@njit(...)``, ``@vectorize([...])``, ...) or that ``njit(...)(f)`` wraps, by module and name."""
    out = set()
    for path in sorted(SRC.rglob("*.py")):
        module = ".".join(("botlab", *path.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__")
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef):
                for d in node.decorator_list:
                    f = d.func if isinstance(d, ast.Call) else d
                    if (f.id if isinstance(f, ast.Name) else getattr(f, "attr", None)) in DECORATORS:
                        out.add(f"{module}.{node.name}")
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Call)
                  and getattr(node.func.func, "id", None) in DECORATORS and node.args
                  and isinstance(node.args[0], ast.Name)):
                out.add(f"{module}.{node.args[0].id}")
    return out


def test_no_kernel_takes_more_than_eight_parameters():
    kernels = _kernels()
    assert kernels, "no Numba kernel found: the search is broken"
    long_lists = {name: len(sig.parameters) for name, sig in kernels.items()
                  if len(sig.parameters) > MAX_PARAMETERS}
    assert long_lists == {}


def test_every_compiled_function_in_the_source_is_checked():
    # a kernel bound nowhere at module level (made in a function, kept in a class) would escape
    assert _decorated_in_source() <= set(_kernels())
