"""What `pip install .` (not only an editable install) puts into the wheel."""

import pathlib
import tomllib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed_for_setuptools():
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(tool["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "qcsim").rglob("__init__.py")}
    found |= {f"qcsim.{p.parent.name}" for p in (ROOT / "controllers").glob("__init__.py")}
    assert found - listed == set(), "package folders missing from [tool.setuptools] packages"
    assert {"qcsim.controllers", "qcsim.models"} <= listed
    assert tool["package-dir"] == {"qcsim.controllers": "controllers", "qcsim.models": "models"}


def test_the_distribution_name_is_free_and_the_version_written_once():
    """`qcsim` on the package index is another project: the distribution is qcsim-rig, the import
    name and the command stay qcsim; the version is qcsim/_version.py's (pyproject reads it)."""
    import qcsim
    from qcsim._version import __version__

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["project"]["name"] == "qcsim-rig"
    assert project["project"]["scripts"] == {"qcsim": "qcsim.cli:entry"}
    assert "version" not in project["project"] and project["project"]["dynamic"] == ["version"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "qcsim._version.__version__"}
    assert qcsim.__version__ == __version__


def test_the_package_says_it_is_typed():
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "py.typed" in tool["package-data"]["qcsim"] and (ROOT / "qcsim" / "py.typed").is_file()


def test_the_installed_metadata_carries_that_name_and_version():
    import importlib.metadata

    from qcsim._version import __version__

    try:
        version = importlib.metadata.version("qcsim-rig")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("installed under its former name: pip uninstall qcsim; pip install -e '.[test]'")
    assert version == __version__
