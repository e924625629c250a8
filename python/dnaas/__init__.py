"""dnaas: grasp planning for parallel-jaw grippers (dnaas-rs) from Python.

- :func:`plan` plans in this process (the planner of ``dnaas plan --local``; the GIL is
  released while it works) and returns the grasp set as a dict;
- :func:`grasp_poses` gives a set's gripper poses as an ``(N, 4, 4)`` array,
  :func:`export` a set as JSON, CSV, GraspNet ``.npy`` or ROS YAML bytes,
  :func:`mesh_hash` a mesh's cache key, :func:`grippers` the gripper presets;
- :class:`Client` uses a coordinator's HTTP API: upload, submit, wait, cached sets.

Every refusal raises :class:`DnaasError`, whose ``code`` is the HTTP API's error code.
"""

from ._client import Client
from ._errors import DnaasError, PlanWarning
from ._local import FORMATS, MAX_BYTES, export, grasp_poses, grippers, mesh_hash, plan

__all__ = [
    "Client",
    "DnaasError",
    "FORMATS",
    "MAX_BYTES",
    "PlanWarning",
    "export",
    "grasp_poses",
    "grippers",
    "mesh_hash",
    "plan",
]
__version__ = "0.1.0"
