"""The subcommands come from one list (qcsim.studies.commands.COMMANDS), the command line imports
nothing heavy to parse, and the split of the old experiments module left no circle and no writer
that imports qcsim.sim."""

import ast
import pathlib
import subprocess
import sys

from qcsim.studies import commands

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_every_command_module_has_its_four_names_and_the_help_lists_them_in_order():
    modules = commands.command_modules()
    assert list(modules) == [name.replace("_", "-") for name in commands.COMMANDS]
    for module in modules.values():
        assert isinstance(module.HELP, str) and callable(module.add_arguments) and callable(module.run)
    from qcsim.cli import _parser

    choices = _parser()._subparsers._group_actions[0].choices
    assert list(choices) == list(modules)


def test_parsing_a_command_line_imports_no_numpy_mujoco_or_scipy():
    code = ("import sys, qcsim.cli; qcsim.cli._parser().parse_args(['run', '--method', 'A']); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'mujoco', 'scipy', 'rerun'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _imports(path: pathlib.Path) -> set[str]:
    """Every module a file imports, at its top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
    return found


def test_the_writers_import_nothing_of_the_simulation_layer():
    for path in (ROOT / "qcsim" / "outputs").glob("*.py"):
        assert not {m for m in _imports(path) if m.startswith(("qcsim.sim", "qcsim.studies"))}, path.name


def test_batch_and_the_design_and_results_modules_form_no_circle():
    sim = ROOT / "qcsim" / "sim"
    assert not {m for m in _imports(sim / "design.py") | _imports(sim / "results.py") if m == "qcsim.sim.batch"}
    assert not (ROOT / "qcsim" / "sim" / "experiments.py").exists()
