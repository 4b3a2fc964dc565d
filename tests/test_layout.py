"""The package layout: no import circle, a small model-layer root, documented names work."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import footstep_opt

PKG_DIR = Path(footstep_opt.__file__).parent


def _modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> source file."""
    out = {"footstep_opt": PKG_DIR / "__init__.py"}
    for info in pkgutil.walk_packages([str(PKG_DIR)], prefix="footstep_opt."):
        spec = importlib.util.find_spec(info.name)
        assert spec is not None and spec.origin is not None, info.name
        out[info.name] = Path(spec.origin)
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules that module ``name`` imports (anywhere in its body)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = name.split(".")
                parts = parts if is_pkg else parts[:-1]
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        for t in targets:
            # the longest known module prefix of the target
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph``, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m) :] + [m]
            if m not in state:
                c = visit(m)
                if c:
                    return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            c = visit(n)
            if c:
                return c
    return None


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    graph = {n: _imports(n, p, known) for n, p in mods.items()}
    # ``from footstep_opt import alip`` names the module alip, not the package's __init__
    for deps in graph.values():
        deps.discard("footstep_opt")
    return graph


def test_the_import_walker_sees_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_import_circle_inside_the_package():
    graph = _graph()
    # the walker reads the real edges (explicit imports; a sub-module's implicit import of
    # its package's __init__ is Python's, not a circle)
    assert "footstep_opt.cli.options" in graph["footstep_opt.cli.episodes"]
    assert "footstep_opt.cli.errors" in graph["footstep_opt.cli.options"]
    assert "footstep_opt.cli" not in graph["footstep_opt.cli.options"]
    assert _cycle(graph) is None, f"import circle: {' -> '.join(_cycle(graph) or [])}"


ROOT_MODULES = {
    "__init__.py", "alip.py", "terrain.py", "stone_field.py", "instance.py",
    "field_instance.py", "types.py", "episode.py", "closed_loop.py", "planner.py",
    "field_planning.py", "provenance.py", "limits.py",
}  # fmt: skip
"""The model layer (courses, stone fields, instances), the records, the planners and what
both loops share; the rest lives in groups."""


def test_the_root_keeps_only_the_model_layer():
    root = {p.name for p in PKG_DIR.glob("*.py")}
    assert root == ROOT_MODULES, sorted(root ^ ROOT_MODULES)
    for group in ("experiments", "analysis", "cli", "solvers", "formulations", "rom", "sim"):
        assert (PKG_DIR / group / "__init__.py").exists(), group


def test_documented_public_names_import_from_their_paths():
    from footstep_opt.analysis.figures import plot_footprints  # noqa: F401
    from footstep_opt.analysis.viability import run_viability  # noqa: F401
    from footstep_opt.cli import UserError, main  # noqa: F401
    from footstep_opt.experiments.spec import (  # noqa: F401
        Episode,
        EpisodeSpec,
        prepare,
        run_episode,
        run_spec,
    )
    from footstep_opt.experiments.sweep import run_sweep  # noqa: F401
    from footstep_opt.planner import make_planner  # noqa: F401
    from footstep_opt.sim.loop import run_mujoco_episode  # noqa: F401
    from footstep_opt.solvers import BACKENDS, make_backend

    for name in ("ipopt", "sqp-osqp", "mccormick-clarabel", "fixed-timing-osqp"):
        assert name in BACKENDS
        assert make_backend(name, 4, "soft", "exact") is not None


DOCS_PAGES = (
    "decisions", "results", "loops", "baseline", "reproducing", "outputs", "recovery", "cli",
)  # fmt: skip


def test_every_study_imports_and_names_the_docs_page_it_feeds():
    """``footstep_studies`` is a package: each study imports as ``footstep_studies.NAME``
    (``python -m`` runs it, no path set up), and its docstring says which docs page it feeds."""
    import footstep_studies

    root = Path(footstep_studies.__file__).parent
    names = sorted(p.stem for p in root.glob("*.py") if p.stem != "__init__")
    assert names
    for name in names:
        mod = importlib.import_module(f"footstep_studies.{name}")
        doc = mod.__doc__ or ""
        assert any(f"docs/{page}.md" in doc for page in DOCS_PAGES), name
        assert f":mod:`~footstep_studies.{name}`" in footstep_studies.__doc__, name
