"""Fixtures of the Python package's tests: the repository's binaries (built by
`cargo test --workspace` into CARGO_TARGET_DIR), generated meshes, and a real coordinator
process with in-process workers on free loopback ports and a fresh sled directory."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def binary(name: str) -> Path:
    """A workspace binary: $DNAAS_BIN_DIR/name, else the cargo target dir's debug build."""
    base = os.environ.get("DNAAS_BIN_DIR") or os.path.join(
        os.environ.get("CARGO_TARGET_DIR") or ROOT / "target", "debug"
    )
    path = Path(base) / name
    if not path.is_file():
        pytest.fail(f"{path} is not built: run `cargo test --workspace --no-run` first")
    return path


def cylinder(radius: float = 0.02, height: float = 0.08, segments: int = 48):
    """A closed cylinder along z centred on the origin: (vertices, faces), outward winding."""
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
    bottom = np.hstack([ring, np.full((segments, 1), -height / 2)])
    top = np.hstack([ring, np.full((segments, 1), height / 2)])
    vertices = np.vstack([bottom, top, [[0, 0, -height / 2], [0, 0, height / 2]]])
    faces = []
    cb, ct = 2 * segments, 2 * segments + 1
    for i in range(segments):
        j = (i + 1) % segments
        faces += [[i, j, segments + j], [i, segments + j, segments + i]]
        faces += [[cb, j, i], [ct, segments + i, segments + j]]
    return vertices, np.asarray(faces, dtype=np.int64)


def write_obj(path: Path, vertices, faces) -> Path:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(vertices, dtype=float).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces).tolist()]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="session")
def cylinder_obj(tmp_path_factory) -> Path:
    return write_obj(tmp_path_factory.mktemp("meshes") / "cylinder.obj", *cylinder())


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Coordinator:
    """A running dnaas-coordinator; its log is printed when a test using it fails."""

    def __init__(self, work: Path) -> None:
        self.http = free_port()
        zenoh = free_port()
        while zenoh == self.http:
            zenoh = free_port()
        # A private copy: a later cargo build may relink the binary under the tests.
        exe = work / "dnaas-coordinator"
        shutil.copy2(binary("dnaas-coordinator"), exe)
        self.log_path = work / "coordinator.log"
        self.log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [exe, "--workers", "2", "--http", f"127.0.0.1:{self.http}",
             "--listen", f"tcp/127.0.0.1:{zenoh}", "--db", str(work / "db")],
            stdout=self.log, stderr=subprocess.STDOUT,
        )
        self.url = f"http://127.0.0.1:{self.http}"
        self._until_ready()

    def _get(self, path: str) -> bytes | None:
        try:
            with urllib.request.urlopen(self.url + path, timeout=2) as r:
                return r.read()
        except OSError:
            return None

    def _until_ready(self) -> None:
        """Polls until the HTTP API answers and both in-process workers have joined."""
        import json

        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the coordinator exited early:\n{self.tail()}")
            body = self._get("/api/v1/workers")
            if body is not None and len(json.loads(body)["workers"]) >= 2:
                return
            time.sleep(0.05)  # poll interval
        raise RuntimeError(f"the coordinator was not ready within 60 s:\n{self.tail()}")

    def tail(self, lines: int = 60) -> str:
        self.log.flush()
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


@pytest.fixture(scope="module")
def coordinator(tmp_path_factory):
    c = Coordinator(tmp_path_factory.mktemp("coordinator"))
    yield c
    c.stop()
    if c.proc.returncode not in (0, -15):
        pytest.fail(f"the coordinator exited with {c.proc.returncode}:\n{c.tail()}")


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    c = item.funcargs.get("coordinator") if hasattr(item, "funcargs") else None
    if report.failed and isinstance(c, Coordinator):
        report.sections.append(("coordinator log", c.tail()))
