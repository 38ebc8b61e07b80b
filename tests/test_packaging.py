"""What `pip install .` (not only an editable install) puts into the wheel."""

import pathlib
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed_for_setuptools():
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(tool["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "qcsim").rglob("__init__.py")}
    found |= {f"qcsim.{p.parent.name}" for p in (ROOT / "controllers").glob("__init__.py")}
    assert found - listed == set(), "package folders missing from [tool.setuptools] packages"
    assert {"qcsim.controllers", "qcsim.models"} <= listed
    assert tool["package-dir"] == {"qcsim.controllers": "controllers", "qcsim.models": "models"}
