"""The README is a front door: its two commands, its Python examples (and the docs pages') run as
written, it stays short, and every relative link in it and in docs/ leads to a file."""

import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
COMMANDS = ('python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/qcsim reproduce --out runs/reproduce\n'
            'python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/python -m pytest\n')


def _python_blocks(path):
    return [(path, code) for code in re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)]


def test_the_readme_opens_with_its_two_commands():
    assert README.read_text().startswith("# qcsim\n\n```bash\n" + COMMANDS + "```\n")


def test_python_blocks_of_the_readme_run(tmp_path, monkeypatch):
    blocks = _python_blocks(README) + [block for page in DOCS for block in _python_blocks(page)]
    assert _python_blocks(README), "the README has no Python example"
    monkeypatch.chdir(tmp_path)
    for path, code in blocks:
        namespace = {}
        exec(compile(code, str(path), "exec"), namespace)
        if "runs" in namespace:
            api = dict(namespace)
        if "obs" in namespace:
            gym = dict(namespace)
    # The API example: the numbers, the files and the recording it promises.
    assert api["result"].metrics["rms"]["acc_z1"] > 0 and len(api["result"].trajectory["acc_z1_m_per_s2"]) == 1001
    assert (tmp_path / "runs" / "api_b" / "metrics.json").is_file()
    assert [r.config.label for r in api["runs"]] == ["A", "B", "C", "Skyhook"]
    assert len(api["figure"].axes[0].lines) == 4 and (tmp_path / "runs" / "api_abc_skyhook.rrd").is_file()
    assert gym["obs"].shape == (6,) and gym["reward"] < 0  # the Gymnasium example


def test_the_readme_is_a_front_door():
    assert len(README.read_text().splitlines()) <= 220


def _relative_links(path):
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)  # code blocks hold no links
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if not re.match(r"[a-z][a-z0-9+.-]*:", target) and not target.startswith("#"):
            yield target.split("#")[0]


@pytest.mark.parametrize("page", [README, *DOCS], ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_points_to_a_file(page):
    missing = [t for t in _relative_links(page) if not (page.parent / t).exists()]
    assert missing == [], f"{page.name} links to files that do not exist"


def test_the_command_line_page_names_every_flag():
    page = (ROOT / "docs" / "cli.md").read_text()
    top = subprocess.run([sys.executable, "-m", "qcsim", "--help"], capture_output=True, text=True, check=True).stdout
    commands = re.search(r"\{([a-z,-]+)\}", top).group(1).split(",")
    for command in commands:
        assert f"## `qcsim {command}`" in page, f"docs/cli.md has no section for qcsim {command}"
        usage = subprocess.run([sys.executable, "-m", "qcsim", command, "--help"], capture_output=True, text=True,
                               check=True).stdout
        flags = set(re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", usage)) - {"--help"}
        assert {f for f in flags if f"`{f}" not in page} == set(), f"docs/cli.md misses flags of qcsim {command}"
