"""The packages' allowed imports, exactly the table in docs/architecture.md ("Packages and
their allowed imports"), checked on every import statement of every module (lazy ones and
TYPE_CHECKING ones included), plus the real import closures of the companion computer and
of argument parsing, run in a fresh interpreter."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(120)
ROOT = Path(__file__).resolve().parents[1]
OURS = ("uasnet", "scenarios", "mavproto", "sitl", "policies", "autopilot_bridge")

# layer -> the layers of ours it may import (its own layer always allowed); a module belongs
# to the longest layer name that prefixes it
ALLOWED: dict[str, set[str]] = {
    "scenarios": set(),
    "mavproto": set(),
    "sitl.model": {"scenarios"},
    "sitl": {"scenarios", "mavproto", "sitl.model"},
    "policies.heuristics": {"scenarios", "sitl.model"},
    "policies.runtime": {"scenarios", "sitl.model", "policies.heuristics"},
    "policies.envs": {"scenarios", "sitl.model", "policies.heuristics", "policies.runtime"},
    "policies.learners": {
        "scenarios",
        "sitl.model",
        "policies.heuristics",
        "policies.runtime",
        "policies.envs",
    },
    "policies": {"scenarios", "sitl.model", "policies.heuristics", "policies.runtime"},
    "autopilot_bridge": {
        "scenarios",
        "mavproto",
        "sitl.model",
        "policies.heuristics",
        "policies.runtime",
    },
    "uasnet": {
        "scenarios",
        "mavproto",
        "sitl",
        "sitl.model",
        "policies",
        "policies.heuristics",
        "policies.runtime",
        "policies.envs",
        "policies.learners",
        "autopilot_bridge",
    },
}
# third-party packages a layer must never import
FORBIDDEN: dict[str, set[str]] = {
    "scenarios": {"pymavlink", "scipy", "matplotlib", "torch", "ray", "onnxruntime"},
    "mavproto": {"numpy", "scipy", "matplotlib", "torch", "ray", "pydantic"},
    "sitl.model": {"pymavlink", "matplotlib", "torch", "ray", "onnxruntime"},
    "sitl": {"matplotlib", "torch", "ray"},
    "policies.heuristics": {"pymavlink", "matplotlib", "torch", "ray"},
    "policies.runtime": {"pymavlink", "matplotlib", "torch", "ray"},
    "policies.envs": {"pymavlink", "matplotlib", "torch", "ray", "onnxruntime"},
    "policies.learners": {"pymavlink", "ray"},
    "autopilot_bridge": {"matplotlib", "torch", "ray"},
}

# What `uasnet companion` loads of ours, exactly: the companion computer's code.
COMPANION_CLOSURE = {
    "autopilot_bridge", "autopilot_bridge.clock", "autopilot_bridge.commands",
    "autopilot_bridge.companion_cli", "autopilot_bridge.connection", "autopilot_bridge.errors",
    "autopilot_bridge.estimator", "autopilot_bridge.knowledge", "autopilot_bridge.lockstep",
    "autopilot_bridge.missions", "autopilot_bridge.offboard", "autopilot_bridge.params",
    "autopilot_bridge.radio", "autopilot_bridge.runner", "autopilot_bridge.setpoints",
    "autopilot_bridge.telemetry", "autopilot_bridge.urls", "autopilot_bridge.vehicle",
    "mavproto", "mavproto.px4_modes", "mavproto.radio_dialect", "mavproto.signing",
    "mavproto.udp",
    "policies", "policies.heuristics", "policies.heuristics.aoi",
    "policies.heuristics.packet_loss", "policies.runtime", "policies.runtime.catalogue",
    "policies.runtime.features", "policies.runtime.loader", "policies.runtime.onnx_policy",
    "policies.runtime.protocol",
    "scenarios", "scenarios.errors", "scenarios.loader", "scenarios.point_files",
    "scenarios.schema", "scenarios.yaml_file", "sitl", "sitl.model", "sitl.model.arrays",
    "sitl.model.channel",
    "sitl.model.geodesy", "sitl.model.guidance", "sitl.model.interface", "sitl.model.seeds",
    "sitl.model.trajectories", "sitl.model.vehicle",
}  # fmt: skip


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> str:
    best = ""
    for layer in ALLOWED:
        if (module == layer or module.startswith(layer + ".")) and len(layer) > len(best):
            best = layer
    assert best, module
    return best


def imports_of(path: Path) -> set[str]:
    """Absolute module names imported anywhere in the file (relative imports resolved)."""
    own = module_name(path)
    package = own if path.name == "__init__.py" else own.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                names.add(".".join(base + ([node.module] if node.module else [])))
            elif node.module:
                names.add(node.module)
    return names


SOURCES = sorted(
    p for top in OURS for p in (ROOT / top).rglob("*.py") if "_generated" not in p.parts
)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_follow_the_table(path: Path) -> None:
    layer = layer_of(module_name(path))
    for name in imports_of(path):
        top = name.split(".")[0]
        if top in OURS:
            target = layer_of(name)
            assert target == layer or target in ALLOWED[layer], (
                f"{path.relative_to(ROOT)} ({layer}) imports {name} ({target}); "
                f"{layer} may import {sorted(ALLOWED[layer]) or 'nothing of ours'}"
            )
        else:
            assert top not in FORBIDDEN.get(layer, set()), (
                f"{path.relative_to(ROOT)} ({layer}) imports {top}, forbidden in {layer}"
            )


def test_every_package_is_in_the_table_and_the_docs() -> None:
    """docs/architecture.md states the same table the test enforces."""
    doc = (ROOT / "docs" / "architecture.md").read_text()
    rows = dict(re.findall(r"^\| `([a-z_.]+)` \| ([^|]*) \|", doc, flags=re.M))
    assert set(rows) == set(ALLOWED), "docs/architecture.md's table names other layers"
    for layer, allowed in ALLOWED.items():
        stated = set(re.findall(r"`([a-z_.]+)`", rows[layer]))
        assert stated == allowed, f"docs/architecture.md: {layer} may import {sorted(allowed)}"


def loaded_modules(code: str) -> set[str]:
    """The modules loaded after running `code` in a fresh interpreter."""
    probe = code + "\nimport sys\nprint('\\n'.join(sorted(sys.modules)))\n"
    out = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=100
    )
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


def ours(modules: set[str]) -> set[str]:
    return {m for m in modules if m.split(".")[0] in OURS}


def test_the_companion_loads_exactly_its_closure_and_no_torch() -> None:
    mods = loaded_modules("import autopilot_bridge.companion_cli")
    assert ours(mods) == COMPANION_CLOSURE, (
        f"new: {sorted(ours(mods) - COMPANION_CLOSURE)}, gone: "
        f"{sorted(COMPANION_CLOSURE - ours(mods))}"
    )
    heavy = {m.split(".")[0] for m in mods} & {"torch", "matplotlib", "ray", "gymnasium"}
    assert not heavy, f"the companion computer loads {sorted(heavy)}"


def test_scenario_check_loads_nothing_heavy() -> None:
    mods = loaded_modules(
        "import contextlib, io\nfrom uasnet.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['scenario', 'check', 'demo']) == 0\n"
    )
    heavy = {m.split(".")[0] for m in mods} & {
        "pymavlink", "scipy", "matplotlib", "torch", "ray", "onnxruntime", "filterpy", "tqdm"
    }  # fmt: skip
    assert not heavy, f"`uasnet scenario check` loads {sorted(heavy)}"
    assert not {m for m in mods if m == "sitl" or m.startswith("sitl.")}, "it loads the SITL"
    assert ours(mods) <= {"scenarios", "scenarios.errors", "scenarios.loader",
                          "scenarios.point_files", "scenarios.schema", "scenarios.yaml_file",
                          "uasnet", "uasnet.cli",
                          "uasnet.commands", "policies", "policies.runtime",
                          "policies.runtime.catalogue"} | {
        m for m in mods if m.startswith("uasnet.commands.")
    }  # fmt: skip


def test_building_the_parser_loads_none_of_the_work() -> None:
    mods = loaded_modules("from uasnet.cli import build_parser\nbuild_parser()")
    assert ours(mods) - {"scenarios", "scenarios.errors", "scenarios.loader",
                         "scenarios.point_files", "scenarios.schema", "scenarios.yaml_file"} <= {
        m for m in mods if m == "uasnet" or m.startswith(("uasnet.cli", "uasnet.commands"))
    }  # fmt: skip


def test_the_sitl_model_loads_no_mavlink_radio_or_fleet() -> None:
    mods = loaded_modules(
        "import sitl.model.world, sitl.model.geodesy, sitl.model.guidance, sitl.model.arrays"
    )
    assert {m.split(".")[0] for m in mods} & {"pymavlink", "mavproto"} == set()
    sitl_mods = {m for m in mods if m.startswith("sitl.")}
    assert all(m.startswith("sitl.model") for m in sitl_mods), sorted(sitl_mods)


def test_no_environment_switches() -> None:
    for p in SOURCES:
        text = p.read_text()
        assert "os.environ" not in text and "getenv" not in text, p.relative_to(ROOT)


def module_level_imports(path: Path) -> set[str]:
    """Our modules that importing `path` imports: its module-level import statements
    (TYPE_CHECKING blocks and class bodies included), not the lazy ones inside functions."""
    modules = {module_name(p) for p in SOURCES}

    def ours_named(name: str) -> str | None:
        parts = name.split(".")
        for end in range(len(parts), 0, -1):
            if ".".join(parts[:end]) in modules:
                return ".".join(parts[:end])
        return None

    own = module_name(path)
    package = own if path.name == "__init__.py" else own.rpartition(".")[0]
    found: set[str | None] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                continue
            if isinstance(child, ast.Import):
                found.update(ours_named(a.name) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join(up + ([child.module] if child.module else []))
                for alias in child.names:  # a submodule, or a name in the module
                    found.add(ours_named(f"{base}.{alias.name}") or ours_named(base))
            visit(child)

    visit(ast.parse(path.read_text(), filename=str(path)))
    return {m for m in found if m is not None and m != own}


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return cycles


def test_no_import_cycles() -> None:
    """No module of ours imports (at module level, TYPE_CHECKING included) a module that
    imports it back, directly or through others."""
    graph = {module_name(p): module_level_imports(p) for p in SOURCES}
    cycles = import_cycles(graph)
    described = [", ".join(f"{m} imports {sorted(graph[m] & set(c))}" for m in c) for c in cycles]
    assert not cycles, "import cycles: " + "; ".join(described)


def test_ray_is_imported_by_the_experiment_driver_alone() -> None:
    """Ray Tune schedules experiments (uasnet.experiment.driver); nothing else of ours
    imports it."""
    importers = {
        module_name(p) for p in SOURCES if any(n.split(".")[0] == "ray" for n in imports_of(p))
    }
    assert importers == {"uasnet.experiment.driver"}


def test_experiment_check_loads_no_ray() -> None:
    mods = loaded_modules(
        "import contextlib, io\nfrom uasnet.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['experiment', 'check', 'experiments/ch4_clip.yaml']) == 0\n"
    )
    assert "ray" not in {m.split(".")[0] for m in mods}
