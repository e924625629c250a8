"""A client of a dnaas coordinator's HTTP API (``dnaas-coordinator --http``), with the
standard library only: upload meshes, submit and wait for jobs, read cached grasp sets by
mesh hash and params hash. Every refusal raises :class:`DnaasError` with the API's code."""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from typing import Any, Callable

from ._errors import DnaasError
from ._local import checked_arrays
from ._params import params_object

#: Job states after which nothing changes.
TERMINAL = ("done", "failed", "cancelled")


def _obj_text(vertices: Any, faces: Any) -> bytes:
    """An OBJ file of the arrays (shortest round-trip floats, 1-based indices)."""
    v, f = checked_arrays(vertices, faces)
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in v.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f.tolist()]
    return ("\n".join(lines) + "\n").encode()


def _job_id(job: str | dict) -> str:
    return job["job_id"] if isinstance(job, dict) else job


class Client:
    """A coordinator's HTTP API at ``url``; ``timeout`` seconds per HTTP request."""

    def __init__(self, url: str = "http://127.0.0.1:8080", timeout: float = 60.0) -> None:
        self.url = url.rstrip("/")
        self.timeout = timeout

    def __repr__(self) -> str:
        return f"dnaas.Client({self.url!r})"

    # -- HTTP ------------------------------------------------------------------------------

    def _request(
        self,
        method: str,
        path: str,
        body: bytes | None = None,
        query: dict[str, Any] | None = None,
        content_type: str | None = None,
    ) -> tuple[int, Any, bytes]:
        q = {k: v for k, v in (query or {}).items() if v is not None}
        url = self.url + path + ("?" + urllib.parse.urlencode(q) if q else "")
        req = urllib.request.Request(url, data=body, method=method)
        if content_type:
            req.add_header("Content-Type", content_type)
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as r:
                return r.status, r.headers, r.read()
        except urllib.error.HTTPError as e:
            raise self._refusal(e) from None
        except (urllib.error.URLError, OSError) as e:
            reason = getattr(e, "reason", e)
            raise DnaasError("unreachable", f"no answer from {self.url}: {reason}") from None

    @staticmethod
    def _refusal(e: urllib.error.HTTPError) -> DnaasError:
        body = e.read()
        retry = e.headers.get("Retry-After")
        retry_after = float(retry) if retry and retry.isdigit() else None
        try:
            err = json.loads(body)["error"]
            return DnaasError(err["code"], err["message"], e.code, retry_after)
        except (ValueError, KeyError, TypeError):
            text = body.decode(errors="replace").strip()[:200] or e.reason
            return DnaasError(f"http_{e.code}", str(text), e.code, retry_after)

    def _json(self, method: str, path: str, **kw: Any) -> Any:
        return json.loads(self._request(method, path, **kw)[2])

    def _set(self, path: str, format: str) -> dict | bytes:
        _, _, body = self._request("GET", path, query={"format": format})
        return json.loads(body) if format == "json" else body

    # -- meshes ----------------------------------------------------------------------------

    def upload(self, mesh: Any, *, units: str | None = None, name: str | None = None) -> dict:
        """Stores ``mesh`` (a path, a file's bytes, ``(vertices, faces)`` arrays or a
        ``trimesh.Trimesh``) in ``units``; returns ``{mesh_hash, vertices, faces, closed,
        warnings, bounds}``. A path's file name is the listing's name unless ``name`` is
        given."""
        fmt = None
        if isinstance(mesh, (str, os.PathLike)):
            path = os.fspath(mesh)
            with open(path, "rb") as f:
                body = f.read()
            name = name or os.path.basename(os.fsdecode(path))
            ext = os.path.splitext(os.fsdecode(path))[1].lower()
            fmt = {".obj": "obj", ".stl": "stl"}.get(ext)
        elif isinstance(mesh, (bytes, bytearray, memoryview)):
            body = bytes(mesh)
        elif isinstance(mesh, tuple) and len(mesh) == 2:
            body, fmt = _obj_text(*mesh), "obj"
        elif hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
            body, fmt = _obj_text(mesh.vertices, mesh.faces), "obj"
        else:
            raise TypeError(f"mesh: expected a path, bytes or arrays, got {type(mesh).__name__}")
        query = {"format": fmt, "units": units, "name": name}
        return self._json(
            "POST", "/api/v1/meshes", body=body, query=query,
            content_type="application/octet-stream",
        )

    def meshes(self) -> list[dict]:
        """Stored meshes, newest first: ``{hash, name, vertices, faces, closed, bounds,
        created_ms}``."""
        return self._json("GET", "/api/v1/meshes")["meshes"]

    def grasp_sets(self, mesh_hash: str) -> list[dict]:
        """The grasp sets stored for a mesh: ``{params_hash, job_id, created}`` each."""
        return self._json("GET", f"/api/v1/meshes/{mesh_hash}/grasp-sets")

    def grasp_set(self, mesh_hash: str, params_hash: str, format: str = "json") -> dict | bytes:
        """A stored grasp set: a dict for ``json``, else the bytes of ``format`` (``csv``,
        ``graspnet``, ``ros``)."""
        return self._set(f"/api/v1/meshes/{mesh_hash}/grasp-sets/{params_hash}", format)

    # -- jobs ------------------------------------------------------------------------------

    def submit(self, mesh_hash: str, **params: Any) -> dict:
        """Submits a job for a stored mesh with the params object's keywords (as
        :func:`dnaas.plan`'s). Returns ``{job_id, mesh_hash, params_hash, warnings, cached}``;
        ``cached`` is true when the grasp set was already stored (``wait`` returns it at
        once)."""
        body = json.dumps({"mesh_hash": mesh_hash, "params": params_object(params)}).encode()
        status, headers, data = self._request(
            "POST", "/api/v1/jobs", body=body, content_type="application/json"
        )
        reply = json.loads(data)
        if status == 202:
            return {**reply, "cached": False}
        return {
            "job_id": headers.get("x-dnaas-job"),
            "mesh_hash": reply["mesh"]["hash"],
            "params_hash": reply["params_hash"],
            "warnings": reply["mesh"]["warnings"],
            "cached": True,
        }

    def status(self, job: str | dict) -> dict:
        """A job's ``{job_id, state, progress, error, mesh_hash, params_hash, created_ms}``;
        ``progress`` lists ``{stage, done, total}``."""
        return self._json("GET", f"/api/v1/jobs/{_job_id(job)}")

    def cancel(self, job: str | dict) -> dict:
        """Cancels a job; returns its status."""
        return self._json("POST", f"/api/v1/jobs/{_job_id(job)}/cancel")

    def grasps(self, job: str | dict, format: str = "json") -> dict | bytes:
        """A done job's grasp set (as :meth:`grasp_set`)."""
        return self._set(f"/api/v1/jobs/{_job_id(job)}/grasps", format)

    def wait(
        self,
        job: str | dict,
        *,
        progress: Callable[[dict], None] | None = None,
        timeout: float | None = None,
        format: str = "json",
    ) -> dict | bytes:
        """Waits until ``job`` ends and returns its grasp set. ``progress`` is called with
        the status each time it changes (the last call sees the final state). A failed or
        cancelled job raises ``DnaasError`` (``job_failed``, ``job_cancelled``), and so does
        running out of ``timeout`` seconds (``timeout``)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        last = None
        delay = 0.02
        while True:
            s = self.status(job)
            seen = (s["state"], json.dumps(s["progress"]))
            if progress is not None and seen != last:
                progress(s)
            last = seen
            if s["state"] == "done":
                return self.grasps(job, format)
            if s["state"] == "failed":
                raise DnaasError("job_failed", f"job {s['job_id']} failed: {s['error']}")
            if s["state"] == "cancelled":
                raise DnaasError("job_cancelled", f"job {s['job_id']} was cancelled")
            if deadline is not None and time.monotonic() + delay > deadline:
                raise DnaasError(
                    "timeout", f"job {s['job_id']} is still {s['state']} after {timeout} s"
                )
            time.sleep(delay)  # poll interval, growing to 0.5 s
            delay = min(delay * 1.5, 0.5)

    def plan(
        self,
        mesh: Any,
        *,
        progress: Callable[[dict], None] | None = None,
        timeout: float | None = None,
        name: str | None = None,
        **params: Any,
    ) -> dict:
        """Uploads ``mesh``, submits it with ``params`` and waits for its grasp set (a
        cached set comes back at once): :meth:`upload`, :meth:`submit`, :meth:`wait`."""
        uploaded = self.upload(mesh, units=params.get("units"), name=name)
        job = self.submit(uploaded["mesh_hash"], **params)
        return self.wait(job, progress=progress, timeout=timeout)

    # -- cluster ---------------------------------------------------------------------------

    def workers(self) -> list[dict]:
        """The workers the coordinator sees."""
        return self._json("GET", "/api/v1/workers")["workers"]

    def grippers(self) -> list[dict]:
        """The coordinator's gripper presets (as :func:`dnaas.grippers`)."""
        return self._json("GET", "/api/v1/grippers")["grippers"]
