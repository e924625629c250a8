"""Planning in this process: the planner of ``dnaas plan --local``, with the GIL released
while it works, so other Python threads run meanwhile."""

from __future__ import annotations

import json
import os
import warnings
from typing import Any

import numpy as np

from . import _native
from ._errors import DnaasError, PlanWarning
from ._params import params_json

#: Largest mesh file accepted, bytes (the CLI's and a coordinator's default limit).
MAX_BYTES: int = _native.MAX_BYTES

#: The export formats of :func:`export` (the CLI's ``--format``).
FORMATS = ("json", "csv", "graspnet", "ros")


def _refusal(e: _native.NativeError) -> DnaasError:
    code, message = e.args
    return DnaasError(code, message)


def checked_arrays(vertices: Any, faces: Any) -> tuple[np.ndarray, np.ndarray]:
    """``vertices`` as ``(n, 3)`` little-endian float64 and ``faces`` as ``(m, 3)``
    little-endian int64, C order; a wrong shape or type raises ``invalid_mesh``."""
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or v.dtype.kind not in "iuf":
        raise DnaasError(
            "invalid_mesh", f"vertices: expected an (n, 3) array of numbers, got {v.dtype} {v.shape}"
        )
    if f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu":
        raise DnaasError(
            "invalid_mesh", f"faces: expected an (m, 3) array of integers, got {f.dtype} {f.shape}"
        )
    if f.dtype.kind == "u" and f.size and int(f.max()) > np.iinfo(np.int64).max:
        raise DnaasError("invalid_mesh", f"faces: vertex index {int(f.max())} is out of range")
    return np.ascontiguousarray(v, dtype="<f8"), np.ascontiguousarray(f, dtype="<i8")


def _arrays(vertices: Any, faces: Any) -> tuple[str, bytes, bytes]:
    v, f = checked_arrays(vertices, faces)
    return ("arrays", v.tobytes(), f.tobytes())


def _source(mesh: Any) -> tuple:
    """The native mesh source of ``mesh``: a path, a file's bytes, ``(vertices, faces)``
    arrays, or an object with ``vertices`` and ``faces`` (a ``trimesh.Trimesh``)."""
    if isinstance(mesh, (str, os.PathLike)):
        return ("path", os.fsdecode(os.fspath(mesh)))
    if isinstance(mesh, (bytes, bytearray, memoryview)):
        return ("bytes", bytes(mesh), None)
    if isinstance(mesh, tuple) and len(mesh) == 2:
        return _arrays(*mesh)
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        return _arrays(mesh.vertices, mesh.faces)
    raise TypeError(
        "mesh: expected a path, a file's bytes, a (vertices, faces) pair of arrays or a "
        f"mesh with .vertices and .faces, got {type(mesh).__name__}"
    )


def plan(mesh: Any, *, threads: int | None = None, **params: Any) -> dict:
    """Plans grasps for ``mesh`` in this process and returns the grasp set.

    ``mesh`` is a path to an OBJ or STL file, a file's bytes, a ``(vertices, faces)`` pair
    (``(n, 3)`` floats and ``(m, 3)`` integer indices) or a ``trimesh.Trimesh``. The keywords
    are the HTTP API's params object: ``profile``, ``seed``, ``units``, ``gripper`` (a dict
    of ``preset``, ``width``, ``finger_length``, ``fingertip_thickness``,
    ``fingertip_width``, ``offset``, or a preset's name), ``friction``, ``metric``,
    ``grasps``, ``samples``, ``com``. ``threads`` planning threads (default: one per core).

    The set equals ``dnaas plan --local``'s JSON for the same mesh and keywords (the same
    seed gives the same grasps, byte for byte once serialised by :func:`export`) but for
    ``timings_ms``. Its mesh warnings are also issued as :class:`PlanWarning`.
    """
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise DnaasError("invalid_params", f"threads = {threads!r}: expected an integer >= 1")
    source = _source(mesh)
    try:
        text = _native.plan(source, params_json(params), threads or 0)
    except _native.NativeError as e:
        raise _refusal(e) from None
    grasp_set = json.loads(text)
    for w in grasp_set["mesh"]["warnings"]:
        warnings.warn(w, PlanWarning, stacklevel=2)
    return grasp_set


def mesh_hash(mesh: Any, units: str = "m") -> str:
    """The canonical hash of ``mesh`` (any form :func:`plan` takes) read in ``units``: the
    ``mesh_hash`` a coordinator stores it under, whatever the file's vertex order or
    duplicates."""
    source = _source(mesh)
    try:
        return _native.mesh_hash(source, units)
    except _native.NativeError as e:
        raise _refusal(e) from None


def export(grasp_set: dict, format: str = "json", compact: bool = False) -> bytes:
    """``grasp_set`` in ``format``: ``json`` (pretty unless ``compact``), ``csv``,
    ``graspnet`` (the ``.npy`` that graspnetAPI's ``GraspGroup().from_npy`` loads) or
    ``ros`` (``geometry_msgs/PoseArray`` YAML): the bytes the CLI's ``--format`` writes."""
    try:
        return _native.encode(json.dumps(grasp_set), format, compact)
    except _native.NativeError as e:
        raise _refusal(e) from None


def grasp_poses(grasp_set: dict) -> np.ndarray:
    """The grasps' gripper poses as an ``(N, 4, 4)`` float64 array, best grasp first: each
    a rigid transform from the grasp frame (x the approach, y the closing axis, z = x × y,
    origin the grasp centre) to the mesh frame."""
    poses = [g["pose"] for g in grasp_set["grasps"]]
    return np.asarray(poses, dtype=np.float64).reshape(len(poses), 4, 4)


def grippers() -> list[dict]:
    """The gripper presets: name, model, numbers (metres) and the source of each number."""
    return json.loads(_native.grippers())
