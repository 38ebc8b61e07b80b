"""The README's Python examples run as written."""

import pathlib
import re

README = pathlib.Path(__file__).resolve().parent.parent / "README.md"


def test_python_blocks_of_the_readme_run(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "the README has no Python example"
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        namespace = {}
        exec(compile(code, str(README), "exec"), namespace)
        namespace_of = dict(namespace)
        if "result" in namespace:
            api = namespace_of
    # The API example: the numbers, the files and the recording it promises.
    assert api["result"].metrics["rms"]["acc_z1"] > 0 and len(api["result"].trajectory["acc_z1_m_per_s2"]) == 1001
    assert (tmp_path / "runs" / "api_b" / "metrics.json").is_file()
    assert [r.config.label for r in api["runs"]] == ["A", "B", "C", "Skyhook"]
    assert len(api["figure"].axes[0].lines) == 4 and (tmp_path / "runs" / "api_abc_skyhook.rrd").is_file()
    assert namespace["obs"].shape == (6,) and namespace["reward"] < 0  # the Gymnasium example
