"""The one direction of data flow, checked on the source: which package may import which.

config → campaign (vehicles) → d → likelihood → hypotheses → decisions → records (study) → results.json
/ report. The vehicles know nothing of statistics; the hypothesis and likelihood packages know nothing
of vehicles or campaigns; the report reads records only (nothing of the campaign or the vehicles),
and nothing but the command line and the study runner imports the report.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "bayesval"


def _imports(path: Path) -> set[str]:
    """Every ``bayesval.*`` module a file imports (at any depth of the file)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m == "bayesval" or m.startswith("bayesval.")}


def _modules(package: str) -> list[Path]:
    base = SRC / package
    return sorted(base.rglob("*.py")) if base.is_dir() else [SRC / f"{package}.py"]


FORBIDDEN = {
    "vehicles": ("bayesval.hypothesis", "bayesval.likelihood", "bayesval.study", "bayesval.report",
                 "bayesval.campaign", "bayesval.cli"),
    "hypothesis": ("bayesval.vehicles", "bayesval.campaign", "bayesval.study", "bayesval.report",
                   "bayesval.cli", "bayesval.metrics", "bayesval.manoeuvres"),
    "likelihood": ("bayesval.vehicles", "bayesval.campaign", "bayesval.study", "bayesval.report",
                   "bayesval.cli", "bayesval.hypothesis"),
    "report": ("bayesval.vehicles", "bayesval.campaign", "bayesval.cli", "bayesval.metrics",
               "bayesval.manoeuvres"),
    "campaign": ("bayesval.hypothesis", "bayesval.likelihood", "bayesval.study", "bayesval.report",
                 "bayesval.cli"),
}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_only_upstream(package):
    bad = [(p.relative_to(SRC).as_posix(), m) for p in _modules(package) for m in _imports(p)
           if m.startswith(FORBIDDEN[package])]
    assert bad == []


def test_only_the_command_line_and_the_study_runner_import_the_report():
    allowed = {"cli", "study/run.py", "report"}
    importers = sorted({p.relative_to(SRC).as_posix() for p in SRC.rglob("*.py")
                        if any(m.startswith("bayesval.report") for m in _imports(p))})
    assert [f for f in importers if not any(f == a or f.startswith(a + "/") for a in allowed)] == []



def test_no_rich_in_the_library_below_the_command_line():
    """Only the command line, the terminal tables and the one progress renderer use rich."""
    users = [p.relative_to(SRC).as_posix() for p in SRC.rglob("*.py")
             if not p.relative_to(SRC).as_posix().startswith(("cli/", "report/tables.py", "progress.py"))
             and ("import rich" in p.read_text() or "from rich" in p.read_text())]
    assert users == []
