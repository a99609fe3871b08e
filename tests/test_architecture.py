"""Imports follow the data: no module imports a later stage, side-by-side stages stay apart, and there is
no import cycle. Read from the source with `ast`, lazy imports inside functions included."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "egotrav"

#: The stages in the order data flows through them; a module may import its own stage or an earlier one.
#: Stages of one rank stand side by side and import neither each other (train and deploy both build on
#: model; poses and annotate are not side by side: annotate reads what poses writes).
STAGES = {
    "egotrav": 0, "errors": 0, "files": 0, "results": 0, "weights": 0, "config": 0, "logs": 0, "geometry": 0, "camera": 0, "page": 0, "viz": 0, "processes": 0,
    "io": 1, "synthetic": 2, "telemetry": 2, "poses": 3, "annotate": 4, "campaign": 5, "model": 5, "review": 5, "train": 6, "deploy": 6,
    "evaluate": 7, "experiments": 8, "demo": 9, "reference": 9, "cli_options": 10, "cli_shared": 10, "cli_robot": 11,
    "cli_evaluate": 11, "cli": 12,
}


def imports() -> dict[str, set[str]]:
    """Each module (dotted name) and the egotrav modules it imports anywhere in its file."""
    graph = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("egotrav"):
                found.add(node.module)
            elif isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names if alias.name.startswith("egotrav"))
        graph[name] = found - {name}
    return graph


def stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def test_every_module_belongs_to_a_known_stage():
    assert {stage(module) for module in imports()} <= set(STAGES)


def test_no_module_imports_a_later_stage_or_a_side_by_side_one():
    wrong = []
    for module, targets in imports().items():
        for target in targets:
            here, there = stage(module), stage(target)
            if STAGES[there] > STAGES[here] or (STAGES[there] == STAGES[here] and here != there and STAGES[here] > 0):
                wrong.append(f"{module} -> {target}")
    assert not wrong, wrong


def test_there_is_no_import_cycle():
    graph = imports()
    modules = {m for m in graph} | {t for targets in graph.values() for t in targets}
    state: dict[str, int] = {}
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in graph.get(module, ()):
            if state.get(target) == 1:
                cycles.append(path[path.index(target):] + [target] if target in path else [module, target])
            elif target not in state:
                visit(target, path + [target])
        state[module] = 2

    for module in sorted(modules):
        if module not in state:
            visit(module, [module])
    assert not cycles, cycles


def test_the_robot_verbs_import_nothing_the_robot_install_lacks():
    """The runtime, the map and the planner, and the command line around them, load neither torch nor what the
    `robot` extra leaves out (SciPy, PyAV, matplotlib): tests/test_packaging.py's install test runs them in
    such an environment, this guards every change in seconds."""
    import subprocess
    import sys

    code = ("import sys, egotrav.cli, egotrav.cli_robot, egotrav.deploy.runtime, egotrav.deploy.navigate, "
            "egotrav.deploy.predict; print(sorted(m for m in ('torch', 'transformers', 'scipy', 'av', "
            "'matplotlib') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.stdout.strip() == "[]", result.stderr


def test_only_egotrav_files_puts_files_in_place():
    """One atomic writer: a module that renames a file over another, or syncs one, does it through egotrav.files."""
    wrong = []
    for path in PACKAGE.rglob("*.py"):
        if path.name == "files.py" and path.parent == PACKAGE:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in ("fsync", "rename") or (
                    isinstance(node, ast.Attribute) and node.attr == "replace" and getattr(node.value, "id", "") == "os"):
                wrong.append(f"{path.relative_to(PACKAGE)}:{node.lineno} .{node.attr}")
    assert not wrong, wrong


#: What opens calibration, trajectory and telemetry files (a module, or a module's readers by name prefix):
#: annotate and deploy get a recording's poses as one PosedRecording (or RGBDPoses) from egotrav.io.posed.
POSE_READERS = {"egotrav.io.calibration": "", "egotrav.io.gopro": "", "egotrav.telemetry": "",
                "egotrav.io.poses_report": "", "egotrav.io.trajectory": "read_", "egotrav.io.imu": "read_"}


def imported_names() -> dict[str, set[str]]:
    """Each module (dotted name) and what it imports: `module` for a whole module, `module.name` for a name."""
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                names.update(f"{node.module}.{alias.name}" for alias in node.names)
            elif isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
        found[".".join(parts)] = names
    return found


def test_annotate_and_deploy_open_no_calibration_trajectory_or_telemetry_file():
    wrong = [f"{module} -> {name}" for module, names in imported_names().items()
             if stage(module) in ("annotate", "deploy") for name in names
             for reader, prefix in POSE_READERS.items()
             if name == reader or name.startswith(reader + "." + prefix)]
    assert not wrong, wrong


#: The most lines a function may have (its decorators and docstring included): longer ones are steps to name.
MAX_FUNCTION_LINES = 60


def test_no_function_is_longer_than_the_limit():
    long = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, long


def test_the_command_line_is_thin():
    """cli.py parses, calls and prints; its flags are declared in cli_options.py, what it shares (error handling
    included) is in cli_shared.py."""
    assert len((PACKAGE / "cli.py").read_text().splitlines()) <= 400
