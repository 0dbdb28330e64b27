"""The tree's layering holds: core imports neither the web layer nor the contract; no Python
module of core, api_schemas or app is over about 450 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# What each layer may import beyond the standard library and itself.
ALLOWED = {
    "core": {"numpy", "scipy", "core"},
    "api_schemas": {"numpy", "pydantic", "pydantic_core", "orjson", "core", "api_schemas"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_layer_imports_only_what_it_may(package: str) -> None:
    import sys

    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    offenders = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        extra = _imports(path) - stdlib - ALLOWED[package]
        if extra:
            offenders[str(path.relative_to(ROOT))] = sorted(extra)
    assert not offenders, f"{package} imports outside its layer: {offenders}"


def _public_names(package: str) -> dict[str, object]:
    """Every name a package's modules export (``__all__``), the package's own included."""
    import importlib

    names: dict[str, object] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        module = importlib.import_module(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
        names.update({name: getattr(module, name) for name in getattr(module, "__all__", ())})
    return names


def test_the_core_and_the_contract_share_no_public_name() -> None:
    """One name, one thing: the core's SI data (GeodeticSite, SpecificForceHistory...) and the
    contract's documents (Site, AccelerationHistory... the OpenAPI component names) differ."""
    core_names, contract_names = _public_names("core"), _public_names("api_schemas")
    # A name the contract re-exports from the core (the Literal ``Branch``) is one thing.
    shared = {
        n
        for n in core_names.keys() & contract_names.keys()
        if core_names[n] is not contract_names[n]
    }
    assert not shared, f"two things, one name, in core and api_schemas: {sorted(shared)}"


MAX_MODULE_LINES = 450
# Modules allowed over the limit, each with the ceiling it may not grow past (none today).
OVERSIZED_MODULES: dict[str, int] = {}


# Python modules only: app/web's static assets (HTML, JS, CSS, vendored bundles) are not concerned.
@pytest.mark.parametrize("package", ["core", "api_schemas", "app"])
def test_no_module_is_over_about_450_lines(package: str) -> None:
    too_long = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        name = str(path.relative_to(ROOT))
        n = len(path.read_text().splitlines())
        if n > OVERSIZED_MODULES.get(name, MAX_MODULE_LINES):
            too_long[name] = n
    assert not too_long, f"{package} modules over {MAX_MODULE_LINES} lines: {too_long}"
    stale = {name for name in OVERSIZED_MODULES if not (ROOT / name).exists()}
    assert not stale, f"allowances for modules that no longer exist: {stale}"
