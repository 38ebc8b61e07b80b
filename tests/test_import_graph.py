"""qcsim's import graph, read from the source with `ast` (imports at module level and inside
functions alike, and `importlib.import_module("qcsim....")` with a literal name): no circle, and
every import runs down the layers, never up.

The layers, bottom to top (qcsim/__init__.py names them), and what each may import besides itself:
  base         qcsim._version, qcsim.errors, qcsim.lifetime: nothing of qcsim's.
  controllers  the control laws (the repository's controllers/): base only; pure numpy and scipy.
  outputs      files, figures, recordings of plain data (arrays, dicts, text): the methods'
               registry (controllers.methods: each method's label and colour) and base, so any
               layer above can write with them.
  rig          the rig and its physics: controllers (the design model, the delay line), base.
  sim          one run and batches: rig, controllers, outputs, base.
  gym          the Gymnasium environment (qcsim.gym): one run's loop, so sim and below.
  studies      reproduction, tuning, sweeps, benchmark, identification: gym and below.
  api          the Python API (qcsim.api): studies and below.
  cli          the command line (qcsim.cli, qcsim.__main__) and the package's lazy front door
               (qcsim/__init__.py): anything.
"""

import ast
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
ORDER = ("base", "controllers", "outputs", "rig", "sim", "gym", "studies", "api", "cli")
# Which layers each may import (itself included): ORDER's rank.
ALLOWED = {layer: set(ORDER[:i + 1]) for i, layer in enumerate(ORDER)}
# Circles still in the code, each with its reason; none may be added.
# None today: sim/experiments.py was split into sim.design, sim.results, sim.batch.run and
# outputs.run_files, so the batch no longer imports what calls it.
KNOWN_CIRCLES: set[frozenset] = set()
# Imports up the layers still in the code, (importer, imported) with the reason; none may be added.
# None today: the rig's parameters read from the MJCF beside their class (no rig/model <-> rig/params
# circle), outputs stamp the version from qcsim._version, the Gym environment builds its settings
# with sim.config, identify's road, controller and figure live in their layers.
KNOWN_UPWARD: dict[tuple[str, str], str] = {}

def _modules() -> dict[str, pathlib.Path]:
    found = {}
    for base, package in ((ROOT / "qcsim", "qcsim"), (ROOT / "controllers", "qcsim.controllers")):
        for path in base.rglob("*.py"):
            parts = [package, *path.relative_to(base).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


MODULES = _modules()


def _targets(module: str, path: pathlib.Path, node) -> list[str]:
    """The qcsim modules one import statement (or import_module call) loads by name."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom):
        if node.level:
            package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
            package = package[:len(package) - (node.level - 1)]
            source = ".".join(package + ([node.module] if node.module else []))
        else:
            source = node.module
        # `from package import name`: the submodule if there is one, else the package itself
        return [f"{source}.{a.name}" if f"{source}.{a.name}" in MODULES else source for a in node.names]
    name = node.args[0].value  # importlib.import_module("...")
    return [name]


def _is_import_module(node) -> bool:
    return (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
            and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str))


def _graph() -> dict[str, set[str]]:
    graph = {}
    for module, path in MODULES.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.Import, ast.ImportFrom)) or _is_import_module(node):
                edges |= {t for t in _targets(module, path, node) if t in MODULES and t != module}
        graph[module] = edges
    return graph


GRAPH = _graph()


def layer(module: str) -> str:
    if module in ("qcsim", "qcsim.cli", "qcsim.__main__"):
        return "cli"
    if module in ("qcsim._version", "qcsim.errors", "qcsim.lifetime"):
        return "base"
    part = module.split(".")[1]
    if part in ("api", "gym"):
        return part
    assert part in ORDER, f"{module}: a module outside every layer (add it to one in tests/test_import_graph.py)"
    return part


def _circles(graph) -> list[list[str]]:
    """Every strongly connected set of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read_from_every_module():
    # A few imports known to be there, at module level and inside functions.
    assert "qcsim.rig.params" in GRAPH["qcsim.rig.model"]  # module level
    assert "qcsim.sim.plugins" in GRAPH["qcsim.sim.design"]  # inside make_controller()
    assert "qcsim.outputs.figures" in GRAPH["qcsim"]  # importlib.import_module in __getattr__
    assert "qcsim.controllers.replay" in GRAPH["qcsim.studies.identify"]
    assert {layer(m) for m in MODULES} == set(ORDER)


def test_no_import_circle():
    circles = {frozenset(c) for c in _circles(GRAPH)}
    assert circles <= KNOWN_CIRCLES, [sorted(c) for c in circles - KNOWN_CIRCLES]


def test_the_rig_model_and_parameters_are_no_circle():
    assert "qcsim.rig.model" not in GRAPH["qcsim.rig.params"]


def test_every_import_runs_down_the_layers():
    upward = {(m, t) for m, targets in GRAPH.items() for t in targets if layer(t) not in ALLOWED[layer(m)]}
    assert upward <= set(KNOWN_UPWARD), sorted(f"{m} ({layer(m)}) imports {t} ({layer(t)})"
                                               for m, t in upward - set(KNOWN_UPWARD))


def test_the_version_and_the_gym_need_no_layer_above():
    assert "qcsim" not in GRAPH["qcsim.outputs.folders"]  # the version from qcsim._version
    assert "qcsim.api" not in GRAPH["qcsim.gym"]


def test_the_controllers_import_nothing_of_qcsim_but_each_other():
    for module in (m for m in MODULES if layer(m) == "controllers"):
        assert all(layer(t) == "controllers" for t in GRAPH[module]), (module, GRAPH[module])


_PROBE = """
import importlib, io, json, sys
import matplotlib, mujoco
before = [matplotlib.get_backend(), repr(mujoco.get_mju_user_warning())]
for name in sys.argv[1:]:
    importlib.import_module(name)
imported = [matplotlib.get_backend(), repr(mujoco.get_mju_user_warning())]
from qcsim.outputs.figures import new_figure
fig = new_figure(figsize=(2, 2))
fig.subplots().plot([0, 1], [1, 0])
fig.savefig(io.BytesIO(), format="png")
drawn = [matplotlib.get_backend(), repr(mujoco.get_mju_user_warning())]
print(json.dumps({"before": before, "imported": imported, "drawn": drawn,
                  "pyplot": "matplotlib.pyplot" in sys.modules}))
"""


def _module_level_calls(tree):
    """The calls a module makes when imported: in its top-level statements (and their if/try/with
    blocks), not inside a function or class body."""
    todo, calls = list(tree.body), []
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            continue
        if isinstance(node, ast.Call):
            calls.append(node)
        todo.extend(ast.iter_child_nodes(node))
    return calls


def test_no_module_sets_a_backend_or_a_handler_when_imported():
    """The fast check of the next test's facts: no module of qcsim calls matplotlib.use or
    mujoco.set_mju_user_warning, or imports pyplot, when it is imported."""
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        names = {getattr(c.func, "attr", getattr(c.func, "id", None)) for c in _module_level_calls(tree)}
        assert not names & {"use", "set_mju_user_warning"}, module
        for node in (n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))):
            names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
            assert not any("pyplot" in name for name in names), module


@pytest.mark.slow  # a fresh interpreter importing all of qcsim: about 2 s
def test_importing_qcsim_or_drawing_changes_no_backend_and_no_warning_handler():
    """Importing every module of qcsim (the Gym environment and Rerun's included), and drawing a
    figure, leave matplotlib's backend and MuJoCo's warning handler as they were and load no
    pyplot: a notebook's or a program's own stay theirs. In a fresh interpreter (matplotlib
    chooses its backend once per process), with a backend that is not qcsim's former Agg."""
    import json

    names = sorted(m for m in MODULES if m != "qcsim.__main__")
    proc = subprocess.run([sys.executable, "-c", _PROBE, *names], capture_output=True, text=True, timeout=120,
                          env={"MPLBACKEND": "svg", "PATH": "/usr/bin:/bin"}, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout)
    assert seen["before"][0] == "svg"
    assert seen["imported"] == seen["before"] and seen["drawn"] == seen["before"], seen
    assert not seen["pyplot"]


def test_the_engine_sets_its_warning_handler_when_it_builds_rigs():
    """MuJoCo's warnings are kept by qcsim (never MUJOCO_LOG.TXT in the user's folder) from the
    first rig on: set when MujocoRigs is built, and setting it again changes nothing."""
    import mujoco

    from qcsim.rig import simulators
    from qcsim.rig.params import RigParameters
    from qcsim.rig.roads import SineRoad

    previous = mujoco.get_mju_user_warning()
    try:
        mujoco.set_mju_user_warning(None)
        simulators.MujocoRigs([RigParameters.default()], [SineRoad()])
        assert mujoco.get_mju_user_warning() is simulators._keep_warning
        simulators.keep_engine_warnings()
        assert mujoco.get_mju_user_warning() is simulators._keep_warning
    finally:
        mujoco.set_mju_user_warning(previous)


def test_a_run_that_records_nothing_loads_no_rerun(tmp_path):
    """`qcsim run` without --rrd, --spawn, --connect or --serve-web never imports Rerun (0.4 s of a
    command's start): checked in a fresh interpreter, where nothing else has loaded it."""
    probe = ("import sys; from qcsim.cli import main; code = main(sys.argv[1:]); "
             "print(code, 'rerun' in sys.modules, 'matplotlib' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", probe, "run", "--duration", "0.2", "--transient", "0.1",
                           "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-3:] == ["0", "False", "False"], proc.stdout
