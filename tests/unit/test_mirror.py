"""The numba tracer and the OpenCL kernel mirror each other (scatterlib/mirror.py).

Static checks of the sources, no device needed: every mirrored function is defined on both
sides, in the same order; every function either side defines is mirrored or listed as
belonging to one side only (OpenCL-only ones between the kernel's OPENCL ONLY fences); the
table in docs/opencl.md is the one generated from the list. The two sides' behaviour is
compared by tests/statistical/test_opencl.py (recorded paths and tallies of the same photons).
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from scatterlib.mirror import (
    MIRRORED, NUMBA_MODULES, NUMBA_ONLY, OPENCL_ONLY, fences, markdown_table, opencl_functions,
)
from scatterlib.tracer_opencl import KERNEL_PATH

ROOT = Path(__file__).resolve().parents[2]
MIRRORED_NAMES = [m.name for m in MIRRORED]


def numba_functions() -> list[tuple[str, str]]:
    """(module, name) of every numba-compiled top-level function, modules in NUMBA_MODULES
    order, functions in source order."""
    out = []
    for mod in NUMBA_MODULES:
        path = ROOT / (mod.replace(".", "/") + ".py")
        for node in ast.parse(path.read_text()).body:
            if not isinstance(node, ast.FunctionDef):
                continue
            decorators = [d.func if isinstance(d, ast.Call) else d for d in node.decorator_list]
            if any(isinstance(d, ast.Name) and d.id in ("njit", "vectorize") for d in decorators):
                out.append((mod, node.name))
    return out


def test_mirrored_names_are_unique_and_sides_disjoint():
    assert len(set(MIRRORED_NAMES)) == len(MIRRORED_NAMES)
    assert not set(MIRRORED_NAMES) & set(NUMBA_ONLY)
    assert not set(MIRRORED_NAMES) & set(OPENCL_ONLY)
    assert not set(NUMBA_ONLY) & set(OPENCL_ONLY)


def test_numba_side_defines_each_mirrored_function_in_order():
    found = numba_functions()
    mirrored = [(mod, name) for mod, name in found if name in MIRRORED_NAMES]
    assert mirrored == [(m.module, m.name) for m in MIRRORED]
    unlisted = [name for _, name in found if name not in MIRRORED_NAMES + list(NUMBA_ONLY)]
    assert not unlisted, f"numba functions neither mirrored nor numba-only: {unlisted}"
    assert {name for _, name in found} >= set(NUMBA_ONLY)
    for m in MIRRORED:  # and each is a compiled function, importable where the list says
        assert hasattr(getattr(importlib.import_module(m.module), m.name), "py_func"), m.name


def test_opencl_side_defines_each_mirrored_function_in_order():
    defs = opencl_functions(KERNEL_PATH.read_text())
    names = [n for n, _, _ in defs]
    assert len(set(names)) == len(names), "a kernel function is defined twice"
    common = [n for n, _, fenced in defs if not fenced]
    assert common == MIRRORED_NAMES, ("the kernel's functions outside the OPENCL ONLY fences "
                                      "differ from scatterlib.mirror.MIRRORED")
    fenced = [n for n, _, f in defs if f]
    assert sorted(fenced) == sorted(OPENCL_ONLY), "OpenCL-only functions and fences"


def test_fences_are_balanced():
    kinds = [kind for _, kind in fences(KERNEL_PATH.read_text())]
    assert len(kinds) >= 4 and kinds == ["open", "close"] * (len(kinds) // 2), kinds


@pytest.mark.parametrize("broken", ["drop", "swap"])
def test_parser_sees_a_missing_or_misplaced_function(broken):
    """The check is not vacuous: a kernel without rotate, or with space_bin and direction_bin
    swapped, no longer lists the mirrored names."""
    lines = KERNEL_PATH.read_text().splitlines(keepends=True)
    start = {name: line - 1 for name, line, _ in opencl_functions("".join(lines))}
    if broken == "drop":
        i = start["rotate"]
        lines[i] = lines[i].replace("rotate(", "rotate_renamed(")
    else:  # move the lines from space_bin's definition up to direction_bin's to after it
        a, b, c = start["space_bin"], start["direction_bin"], start["score_collision"]
        lines = lines[:a] + lines[b:c] + lines[a:b] + lines[c:]
    common = [n for n, _, fenced in opencl_functions("".join(lines)) if not fenced]
    assert common != MIRRORED_NAMES
    if broken == "drop":
        assert "rotate" not in common and "rotate_renamed" in common
    else:  # the same names, in another order
        assert sorted(common) == sorted(MIRRORED_NAMES)


def test_docs_table_is_the_generated_one():
    doc = (ROOT / "docs" / "opencl.md").read_text()
    assert markdown_table() in doc, ("docs/opencl.md's function table is out of date; "
                                     "paste the output of python -m scatterlib.mirror")
