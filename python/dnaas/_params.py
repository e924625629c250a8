"""Keyword arguments to the params object of the HTTP API (``POST /api/v1/jobs``'s
``params``): the same names, checked by the planner (an unknown name or a bad value raises
``DnaasError`` with code ``invalid_params`` naming it)."""

from __future__ import annotations

import json
from typing import Any


def _plain(value: Any) -> Any:
    """NumPy scalars and arrays as plain numbers and lists, for JSON."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not a parameter value")


def params_object(params: dict[str, Any]) -> dict[str, Any]:
    """The params object of ``params``: ``gripper="franka-hand"`` is short for
    ``gripper={"preset": "franka-hand"}``; a ``None`` value means the default."""
    out = {k: v for k, v in params.items() if v is not None}
    if isinstance(out.get("gripper"), str):
        out["gripper"] = {"preset": out["gripper"]}
    return out


def params_json(params: dict[str, Any]) -> str:
    """The params object of ``params`` as JSON text."""
    return json.dumps(params_object(params), default=_plain)
