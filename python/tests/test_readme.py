"""The README's Python examples run as written (the client's against a test coordinator)."""

from __future__ import annotations

import os
import re

from conftest import ROOT

README_URL = "http://127.0.0.1:8080"


def python_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_readme_examples_run(coordinator, tmp_path, capsys):
    local, remote = python_blocks()
    assert README_URL in remote
    namespace: dict = {}
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(local, "README.md (local example)", "exec"), namespace)
        assert (tmp_path / "grasps.npy").stat().st_size > 128
        assert namespace["poses"].shape == (len(namespace["grasps"]["grasps"]), 4, 4)
        assert len(namespace["poses"]) > 0
        remote = remote.replace(README_URL, coordinator.url)
        exec(compile(remote, "README.md (client example)", "exec"), namespace)
    finally:
        os.chdir(cwd)
    out = capsys.readouterr().out
    assert "grasps, best quality" in out
    assert "unknown_mesh 404" in out
    assert namespace["stored"] == namespace["remote"]
    local_set, remote_set = namespace["grasps"], namespace["remote"]
    assert local_set["grasps"] == remote_set["grasps"]
