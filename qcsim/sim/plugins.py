"""Users' controllers: a factory named by a SPEC, wherever a method letter can go.

A SPEC is one of
  * `package.module:NAME`  a factory in an importable module;
  * `path/to/file.py:NAME` a factory in a Python file (the path is kept absolute in settings files);
  * `NAME`                 a factory an installed package offers under the entry-point group
                           `qcsim.controllers` (pyproject: [project.entry-points."qcsim.controllers"]).
The factory (a class or a function) is called once per run as `factory(plant, **options)` with
the run's `qcsim.controllers.design_model.PlantDescription` (A, b, Q, r, Δt, delay periods,
masses, force limit; SI units) and the `[controller] options` table, and returns a controller of
the `qcsim.controllers.base` interface. Every failure names the SPEC: a module that cannot be
imported, a missing name, a factory that raises or returns something that is not a controller.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import pathlib
import sys

from qcsim.errors import QcsimInputError

ENTRY_POINT_GROUP = "qcsim.controllers"
# Factories handed over as Python objects (qcsim.run(..., controller=Factory)), by their SPEC.
_REGISTERED: dict[str, object] = {}
BUILTIN_METHODS = ("A", "B", "C", "D")
CONTROLLER_METHODS = ("reset", "__call__", "signals")  # and the attribute signal_names


def is_builtin(method: str) -> bool:
    return method in BUILTIN_METHODS


def normalise(spec) -> str:
    """The SPEC as stored in settings: a file path made absolute; checked by loading its factory."""
    if not isinstance(spec, str) or not spec.strip():
        raise QcsimInputError("controller", spec, "a method letter A-D or a SPEC: module:NAME, file.py:NAME "
                                                  f"or an entry point of group {ENTRY_POINT_GROUP}")
    spec = spec.strip()
    target, sep, name = spec.rpartition(":")
    if spec in _REGISTERED:
        return spec
    if sep and target.endswith(".py"):
        spec = f"{pathlib.Path(target).expanduser().resolve()}:{name}"
    load_factory(spec)
    return spec


def label(spec: str) -> str:
    """A short name for tables, legends and folders: the letter, or the factory's NAME."""
    return spec if is_builtin(spec) else spec.rpartition(":")[2].rpartition(".")[2] or spec


def spec_of(factory) -> str:
    """The SPEC of a factory given as a Python object (`module:qualified name`), registered in this
    process so that it resolves to that very object; a SPEC string is returned as it is."""
    if isinstance(factory, str):
        return factory
    if not callable(factory):
        raise QcsimInputError("controller", factory, "a factory (class or function) or a SPEC string")
    spec = f"{getattr(factory, '__module__', 'python')}:{getattr(factory, '__qualname__', type(factory).__name__)}"
    _REGISTERED[spec] = factory
    return spec


def load_factory(spec: str):
    """The factory a SPEC names: a registered object, or imported (once per process)."""
    if spec in _REGISTERED:
        return _REGISTERED[spec]
    return _import_factory(spec)


@functools.lru_cache(maxsize=None)
def _import_factory(spec: str):
    target, sep, name = spec.rpartition(":")
    if not sep:
        return _entry_point(spec)
    if not name.isidentifier():
        raise QcsimInputError("controller", spec, "a SPEC ending in :NAME, NAME a Python identifier")
    if target.endswith(".py"):
        module = _module_from_file(spec, target)
    else:
        try:
            module = importlib.import_module(target)
        except Exception as e:  # noqa: BLE001 - any import failure is the user's module's
            raise QcsimInputError("controller", spec, f"an importable module ({type(e).__name__}: {e})") from None
    factory = getattr(module, name, None)
    if not callable(factory):
        what = "is missing" if factory is None else "is not callable"
        raise QcsimInputError("controller", spec, f"a factory (class or function) NAME in {target}; {name} {what}")
    return factory


def _module_from_file(spec: str, path: str):
    file = pathlib.Path(path)
    if not file.is_file():
        raise QcsimInputError("controller", spec, f"an existing Python file ({path} is not one)")
    key = "qcsim_user_" + hashlib.sha256(str(file.resolve()).encode()).hexdigest()[:12]
    if key in sys.modules:
        return sys.modules[key]
    module_spec = importlib.util.spec_from_file_location(key, file)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[key] = module
    try:
        module_spec.loader.exec_module(module)
    except Exception as e:  # noqa: BLE001
        del sys.modules[key]
        raise QcsimInputError("controller", spec, f"a Python file that runs ({type(e).__name__}: {e})") from None
    return module


def _entry_point(name: str):
    found = [ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if not found:
        offered = sorted(ep.name for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))
        raise QcsimInputError("controller", name, "a method letter A-D, module:NAME, file.py:NAME or an entry point of "
                              f"group {ENTRY_POINT_GROUP} (installed: {', '.join(offered) or 'none'})")
    try:
        return found[0].load()
    except Exception as e:  # noqa: BLE001
        raise QcsimInputError("controller", name, f"an entry point that loads ({type(e).__name__}: {e})") from None


def make_controller(spec: str, plant, options: dict | None = None):
    """factory(plant, **options), checked to be a controller; failures are one line naming SPEC."""
    factory = load_factory(spec)
    try:
        controller = factory(plant, **(options or {}))
    except Exception as e:  # noqa: BLE001 - the user's code: report it, never a traceback
        raise QcsimInputError("controller", spec, f"a factory that builds a controller; it raised "
                              f"{type(e).__name__}: {e}") from None
    missing = [m for m in CONTROLLER_METHODS if not callable(getattr(controller, m, None))]
    if missing or not hasattr(controller, "signal_names"):
        missing += [] if hasattr(controller, "signal_names") else ["signal_names"]
        raise QcsimInputError("controller", spec, "a factory returning a controller with reset(), __call__"
                              f"(measurement), signal_names and signals() (qcsim.controllers.base); missing: "
                              f"{', '.join(missing)}")
    return controller
