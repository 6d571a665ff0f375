"""workflow/layout.py, the workflow's results layout (plain Python, not a package module),
loaded once for the tests that build or check result paths."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _load():
    spec = importlib.util.spec_from_file_location("scatterlib_workflow_layout",
                                                  ROOT / "workflow" / "layout.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


layout = sys.modules.get("scatterlib_workflow_layout") or _load()
