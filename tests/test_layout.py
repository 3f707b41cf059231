"""The package's folders follow the paper's pipeline: a stage imports only the stages before
it, and nothing but the application drives the simulator. Imports inside functions and under
``TYPE_CHECKING`` count: they tie the modules together as much as any other."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import vcs

PACKAGE = Path(vcs.__file__).parent

#: The order data flows in (paper: sense -> space -> maps -> i-representation -> planning ->
#: application). ``io`` comes after ``sense`` because the sighting store keeps silhouettes
#: packed as ``vcs.sense`` packs them. The private helpers at the top (``vcs._validation``,
#: ``vcs.errors``, ...) are below every stage.
STAGES = ("sense", "io", "space", "maps", "irep", "plan", "app")


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(path: Path) -> set[str]:
    """Every vcs module ``path`` imports, at any depth of its code."""
    package = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return {name for name in found if name == "vcs" or name.startswith("vcs.")}


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in (*STAGES, "world") else None


def test_the_stages_are_folders():
    for stage in (*STAGES, "world"):
        assert (PACKAGE / stage / "__init__.py").is_file(), stage


@pytest.mark.parametrize("module", sorted(_modules()))
def test_a_stage_imports_only_the_stages_before_it(module):
    own = _stage(module)
    if own is None:
        # the package's __init__ re-exports every stage and __main__ runs the command line;
        # the private helpers import no stage
        if module not in ("vcs", "vcs.__main__"):
            assert {_stage(m) for m in _imports(_modules()[module])} <= {None}, module
        return
    for imported in _imports(_modules()[module]):
        other = _stage(imported)
        if other is None or other == own:
            continue
        if other == "world":
            assert own == "app", f"{module} imports the simulator ({imported})"
        elif own == "world":
            assert other in ("sense", "io", "space"), f"{module} imports {imported}"
        else:
            assert STAGES.index(other) < STAGES.index(own), (
                f"{module} ({own}) imports {imported} ({other}), a later stage"
            )
