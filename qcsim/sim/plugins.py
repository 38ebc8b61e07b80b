"""Users' code named by a SPEC: controllers wherever a method letter can go, and likewise roads
(`[road] kind`, --road) and metrics (`[metrics] extra`, --metric). One loader for all three
(`Group`: the setting its errors name and its entry-point group); this docstring tells the
controllers', qcsim.sim.user_code the roads' and metrics' factories.

A SPEC is one of
  * `package.module:NAME`  a factory in an importable module;
  * `path/to/file.py:NAME` a factory in a Python file (the path is kept absolute in settings files);
  * `NAME`                 a factory an installed package offers under the entry-point group
                           `qcsim.controllers` (pyproject: [project.entry-points."qcsim.controllers"]).
The factory (a class or a function) is called once per run as `factory(plant, **options)` with
the run's `qcsim.controllers.design_model.PlantDescription` (A, b, Q, r, Δt, delay periods,
masses, force limit; SI units) and the `[controller] options` table, and returns a controller of
the `qcsim.controllers.base` interface. Every failure names the SPEC, in one line: a module that
cannot be imported, a missing name, a factory that raises (any exception, `sys.exit()` included;
Ctrl-C stays Ctrl-C) or returns something that is not a controller, or a controller whose
`signal_names` are not distinct column names of their own (`check_interface`).

A file SPEC's module is run again when the file has changed (a Python session sees the edit); it
is compiled in memory, so nothing (no `__pycache__`) is written beside it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import pathlib
import re
import sys

from qcsim.controllers.methods import METHODS
from qcsim.errors import QcsimInputError, describe_exception, one_line  # noqa: F401 - their home is errors

ENTRY_POINT_GROUP = "qcsim.controllers"


@dataclasses.dataclass(frozen=True)
class Group:
    """A kind of user code: `setting`, what its errors name; `entry_points`, its entry-point group;
    `builtin`, what else the setting takes (the start of a message listing the choices)."""

    setting: str
    entry_points: str
    builtin: str


CONTROLLERS = Group("controller", ENTRY_POINT_GROUP, "a method letter A-D")
# Factories handed over as Python objects (qcsim.run(..., controller=Factory)), by their SPEC.
_REGISTERED: dict[str, object] = {}
CONTROLLER_METHODS = ("reset", "__call__", "signals")  # and the attribute signal_names
# The trajectory's own columns (qcsim.sim.simulation.trajectory_of): time_s, the rig's signals
# (qcsim.rig.simulators.PLANT_COLUMNS) and u_command_N. A controller's signal may not take one.
TRAJECTORY_COLUMNS = ("time_s", "u_command_N")
SIGNAL_NAME_MAX_CHARS = 100
# A file SPEC's module, by resolved path: (sha256 of the source it ran, module).
_FILE_MODULES: dict[pathlib.Path, tuple[str, object]] = {}


def is_builtin(method: str) -> bool:
    """A paper method's letter (qcsim.controllers.methods), run by the built-in pipeline."""
    return method in METHODS


def normalise(spec, group: Group = CONTROLLERS) -> str:
    """The SPEC as stored in settings: a file path made absolute; checked by loading its factory."""
    if not isinstance(spec, str) or not spec.strip():
        raise QcsimInputError(group.setting, spec, f"{group.builtin} or a SPEC: module:NAME, file.py:NAME "
                                                   f"or an entry point of group {group.entry_points}")
    spec = spec.strip()
    target, sep, name = spec.rpartition(":")
    if spec in _REGISTERED:
        return spec
    if sep and target.endswith(".py"):
        spec = f"{pathlib.Path(target).expanduser().resolve()}:{name}"
    if not sep and not _ENTRY_POINT_NAME.fullmatch(spec):  # its name becomes a folder's and a column's
        raise QcsimInputError(group.setting, spec, "an entry point name of letters, digits, _, . and - (it names "
                                                   "the run's folder and table column)")
    load_factory(spec, group)
    return spec


_ENTRY_POINT_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


def label(spec: str) -> str:
    """A short name for tables, legends and folders: the letter, or the factory's NAME (never a
    path: a folder separator becomes _)."""
    name = spec if is_builtin(spec) else spec.rpartition(":")[2].rpartition(".")[2] or spec
    return name.replace("/", "_").replace("\\", "_").replace("\x00", "_")


def spec_of(factory, group: Group = CONTROLLERS) -> str:
    """The SPEC of a factory given as a Python object (`module:qualified name`), registered in this
    process so that it resolves to that very object; a SPEC string is returned as it is. Another
    object of the same name (two lambdas, a class defined again) gets its own SPEC, `NAME#2`, ...:
    a SPEC never changes what it runs."""
    if isinstance(factory, str):
        return factory
    if not callable(factory):
        raise QcsimInputError(group.setting, factory, "a factory (class or function) or a SPEC string")
    module, name = getattr(factory, "__module__", None), getattr(factory, "__qualname__", None)
    base = f"{module if isinstance(module, str) else 'python'}:" \
           f"{name if isinstance(name, str) else type(factory).__name__}"
    spec, n = base, 1
    while _REGISTERED.get(spec, factory) is not factory:
        n += 1
        spec = f"{base}#{n}"
    _REGISTERED[spec] = factory
    return spec


def load_factory(spec: str, group: Group = CONTROLLERS):
    """The factory a SPEC names: a registered object as it is; a file's, from the file as it is now
    (run again if it changed); a module's or an entry point's, imported once per process."""
    if spec in _REGISTERED:
        return _REGISTERED[spec]
    target, sep, name = spec.rpartition(":")
    if sep and not name.isidentifier():
        raise QcsimInputError(group.setting, spec, "a SPEC ending in :NAME, NAME a Python identifier")
    if sep and target.endswith(".py"):
        return _factory_in(_module_from_file(spec, target, group), spec, group)
    return _import_factory(spec, group)


@functools.cache
def _import_factory(spec: str, group: Group = CONTROLLERS):
    target, sep, _ = spec.rpartition(":")
    if not sep:
        return _entry_point(spec, group)
    try:
        module = importlib.import_module(target)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001 - any import failure is the user's module's, sys.exit() too
        raise QcsimInputError(group.setting, spec, f"an importable module ({describe_exception(e)})") from None
    return _factory_in(module, spec, group)


def _factory_in(module, spec: str, group: Group = CONTROLLERS):
    target, _, name = spec.rpartition(":")
    try:
        factory = getattr(module, name, None)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001 - a module __getattr__ of the user's
        raise QcsimInputError(group.setting, spec, f"a module offering NAME ({describe_exception(e)})") from None
    if not callable(factory):
        what = "is missing" if factory is None else "is not callable"
        raise QcsimInputError(group.setting, spec, f"a factory (class or function) NAME in {target}; {name} {what}")
    return factory


def _module_from_file(spec: str, path: str, group: Group = CONTROLLERS):
    """The module of a Python file, run once per content: an edited file is run again (a fresh module
    under the same name); an unchanged one is not. Compiled from the bytes read, never from a
    `__pycache__` (nor writing one)."""
    file = pathlib.Path(path)
    try:
        source = file.read_bytes()
    except OSError as e:
        raise QcsimInputError(group.setting, spec, f"an existing Python file ({path} is not one: "
                              f"{e.strerror or type(e).__name__})") from None
    resolved = file.resolve()
    digest = hashlib.sha256(source).hexdigest()
    cached = _FILE_MODULES.get(resolved)
    if cached is not None and cached[0] == digest:
        return cached[1]
    key = "qcsim_user_" + hashlib.sha256(str(resolved).encode()).hexdigest()[:12]
    module = importlib.util.module_from_spec(importlib.util.spec_from_file_location(key, resolved))
    previous = sys.modules.get(key)
    sys.modules[key] = module  # while it runs: dataclasses and pickling look their module up by name
    try:
        exec(compile(source, str(resolved), "exec", dont_inherit=True), module.__dict__)  # noqa: S102 - the user's file
    except KeyboardInterrupt:
        _restore_module(key, previous)
        raise
    except BaseException as e:  # noqa: BLE001 - its failure, sys.exit() included, is the user's file's
        _restore_module(key, previous)
        _FILE_MODULES.pop(resolved, None)
        raise QcsimInputError(group.setting, spec, f"a Python file that runs ({describe_exception(e)})") from None
    _FILE_MODULES[resolved] = (digest, module)
    return module


def _restore_module(key: str, previous) -> None:
    if previous is None:
        sys.modules.pop(key, None)
    else:
        sys.modules[key] = previous


def _entry_point(name: str, group: Group = CONTROLLERS):
    found = [ep for ep in importlib.metadata.entry_points(group=group.entry_points) if ep.name == name]
    if not found:
        offered = sorted(ep.name for ep in importlib.metadata.entry_points(group=group.entry_points))
        raise QcsimInputError(group.setting, name, f"{group.builtin}, module:NAME, file.py:NAME or an entry point of "
                              f"group {group.entry_points} (installed: {', '.join(offered) or 'none'})")
    try:
        return found[0].load()
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001
        raise QcsimInputError(group.setting, name, f"an entry point that loads ({describe_exception(e)})") from None


def call_factory(spec: str, group: Group, what: str, *args, **options):
    """The SPEC's factory called as factory(*args, **options); any failure of the user's code is one
    line naming SPEC: "a factory that builds `what`; it raised ..."."""
    factory = load_factory(spec, group)
    try:
        return factory(*args, **options)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001 - the user's code, sys.exit() too: report it, never a traceback
        raise QcsimInputError(group.setting, spec, f"a factory that builds {what}; it raised "
                              f"{describe_exception(e)}") from None


def make_controller(spec: str, plant, options: dict | None = None):
    """factory(plant, **options), checked to be a controller (`check_interface`); failures are one
    line naming SPEC."""
    controller = call_factory(spec, CONTROLLERS, "a controller", plant, **(options or {}))
    check_interface(controller, spec)
    return controller


@dataclasses.dataclass(frozen=True)
class Interface:
    """What the loop reads of a controller once, before a run (`check_interface`)."""

    signal_names: tuple[str, ...]
    uses_acceleration: bool


def check_interface(controller, who: str) -> Interface:
    """The controller's interface, checked (QcsimInputError naming `who`, its SPEC, if not):
    callable reset, __call__ and signals; `signal_names` a tuple or list of distinct names that can
    head a CSV column (text, printable, no comma or quote, no outer spaces, at most
    SIGNAL_NAME_MAX_CHARS characters) and none of the trajectory's own columns (they would overwrite
    the rig's data); `uses_acceleration`, if given, True or False."""
    def fail(allowed: str):
        raise QcsimInputError("controller", who, allowed)

    interface = "a controller with reset(), __call__(measurement), signal_names and signals() (qcsim.controllers.base)"
    try:
        missing = [m for m in CONTROLLER_METHODS if not callable(getattr(controller, m, None))]
        missing += [] if hasattr(controller, "signal_names") else ["signal_names"]
        names = getattr(controller, "signal_names", ())
        uses_acceleration = getattr(controller, "uses_acceleration", True)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001 - a property of the user's that raises
        fail(f"{interface}; reading them raised {describe_exception(e)}")
    if missing:
        fail(f"a factory returning {interface}; missing: {', '.join(missing)}")
    if not isinstance(names, (tuple, list)):
        fail(f"a controller whose signal_names is a tuple or list of names (got {type(names).__name__})")
    names = tuple(names)
    for name in names:
        problem = _signal_name_problem(name)
        if problem:
            fail(f"a controller whose signal_names are names for trajectory.csv columns: {problem}")
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        fail(f"a controller whose signal_names differ from each other ({', '.join(twice)} given twice)")
    if not isinstance(uses_acceleration, bool):
        fail(f"a controller whose uses_acceleration is True or False (got {type(uses_acceleration).__name__})")
    return Interface(names, uses_acceleration)


def _signal_name_problem(name) -> str:
    """Why `name` cannot be a controller's signal column ("" if it can)."""
    from qcsim.rig.simulators import PLANT_COLUMNS

    if not isinstance(name, str):
        return f"{one_line(name, 40, repr)} ({type(name).__name__}) is not text"
    if not name or len(name) > SIGNAL_NAME_MAX_CHARS:
        return f"{name[:20]!r}… is not 1 to {SIGNAL_NAME_MAX_CHARS} characters long" if name else "'' is empty"
    if not name.isprintable() or name != name.strip() or any(c in name for c in ',"'):
        return f"{name!r} has a comma, a quote, a line break or outer spaces"
    if name in TRAJECTORY_COLUMNS or name in PLANT_COLUMNS:
        return f"{name} is one of the rig's own columns (time_s, the plant's signals, u_command_N)"
    return ""




# ---------------------------------------------------------------------------------------------
# A plug-in's options: the keyword arguments its factory takes, read from its signature.

@dataclasses.dataclass(frozen=True)
class FactoryOptions:
    """The options a factory takes (its keyword parameters after the plant), read once from its
    signature: `defaults` {name: default, or `NO_DEFAULT`}; `any_name`, True if it takes
    `**kwargs` (every name is then taken, and only the given ones are known); `known`, False if
    the signature cannot be read (a builtin): nothing is then checked."""

    defaults: dict
    any_name: bool
    known: bool = True

    def names(self) -> str:
        """The names it takes, for a message."""
        listed = ", ".join(self.defaults)
        return listed or "none"


NO_DEFAULT = object()  # an option the factory requires


def factory_options(spec: str, group: Group = CONTROLLERS) -> FactoryOptions:
    """The options the SPEC's factory takes: `inspect.signature` of it (a class's is its
    `__init__`'s without self), the first parameter (the plant) left out; positional-only
    parameters and `*args` are no options."""
    import inspect

    factory = load_factory(spec, group)
    try:
        parameters = list(inspect.signature(factory).parameters.values())
    except (TypeError, ValueError):  # no signature Python can read: the factory checks its own arguments
        return FactoryOptions({}, any_name=True, known=False)
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    if parameters and parameters[0].kind in positional:
        parameters = parameters[1:]  # the plant description
    defaults = {p.name: NO_DEFAULT if p.default is inspect.Parameter.empty else p.default for p in parameters
                if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)}
    any_name = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters)
    return FactoryOptions(defaults, any_name)


def check_options(spec: str, options: dict, setting: str = "controller.options") -> None:
    """Every option given is one the SPEC's factory takes (a one-line QcsimInputError naming the
    option and listing the ones it takes), of the kind of its default where it has one (a number
    for a number, True or False for a boolean, text for text), and every option it requires is
    given."""
    from qcsim.errors import _kind

    taken = factory_options(spec)
    if not taken.known:
        return
    who = label(spec)
    for name, value in options.items():
        if name not in taken.defaults:
            if taken.any_name:
                continue
            raise QcsimInputError(f"{setting}.{name}", value, f"an option {who} takes: {taken.names()} "
                                                                f"(the keyword arguments of {spec})")
        default = taken.defaults[name]
        wanted = _kind_wanted(default)
        if wanted is not None and not wanted[0](value):
            raise QcsimInputError(f"{setting}.{name}", value, f"{wanted[1]} (the default of {who}'s option is "
                                                                f"{default!r}; got {_kind(value)})")
    missing = [n for n, d in taken.defaults.items() if d is NO_DEFAULT and n not in options]
    if missing:
        raise QcsimInputError(f"{setting}.{missing[0]}", None, f"given: {who} requires the options "
                                                                f"{', '.join(missing)}")


def _is_number(value) -> bool:
    import numbers

    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _kind_wanted(default):
    """(test, words) for an option whose default is `default`; None when its kind says nothing."""
    import numbers

    if isinstance(default, bool):
        return (lambda v: isinstance(v, bool)), "true or false"
    if isinstance(default, numbers.Integral):
        return (lambda v: isinstance(v, numbers.Integral) and not isinstance(v, bool)), "a whole number"
    if isinstance(default, numbers.Real):
        return _is_number, "a number"
    if isinstance(default, str):
        return (lambda v: isinstance(v, str)), "text"
    return None


def effective_options(spec: str, options: dict) -> dict:
    """Every option in effect for a run of the SPEC's factory: its signature's defaults that a
    settings file can hold (numbers, text, booleans, lists, tables; a None default is left out:
    TOML has no None, and leaving it out keeps it), then the options given, in the signature's
    order (a `**kwargs` factory: the given ones after)."""
    from qcsim.outputs.toml_writer import toml_writable

    taken = factory_options(spec)
    out = {name: default for name, default in taken.defaults.items()
           if name in options or (default is not NO_DEFAULT and toml_writable(default))}
    out.update(options)
    return out


def option_from_text(spec: str, name: str, text: str):
    """A `--control NAME=VALUE` option's value from its text, by the kind of the factory's default:
    text for text, `true`/`false` for a boolean, a plain decimal number for a number (a whole
    number for a whole-number default); with no default to go by: true/false a boolean, a plain
    decimal number a number (whole if written without a point or exponent), anything else text."""
    from qcsim.rig.csv_input import NUMBER_RULE, parse_number

    default = factory_options(spec).defaults.get(name, NO_DEFAULT)
    if _kind_wanted(default) is None:  # no default, or one of no kind of its own (None): the plain rules
        default = NO_DEFAULT
    if isinstance(default, str):
        return text
    if isinstance(default, bool) or (default is NO_DEFAULT and text.lower() in ("true", "false")):
        if text.lower() not in ("true", "false"):
            raise QcsimInputError(f"controller.options.{name}", text, "true or false")
        return text.lower() == "true"
    number = parse_number(text)
    if number is None:
        if default is NO_DEFAULT or not _is_number(default):
            return text
        raise QcsimInputError(f"controller.options.{name}", text, f"one of the {NUMBER_RULE}")
    whole = re.fullmatch(r"\s*[+-]?[0-9]+\s*", text) is not None
    return int(text) if whole and (default is NO_DEFAULT or isinstance(default, int)) else number
