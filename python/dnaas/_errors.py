"""The one exception type of the package, and the warning category of planning warnings."""

from __future__ import annotations


class DnaasError(Exception):
    """A refusal, locally or by a coordinator.

    ``code`` is the HTTP API's error code (``invalid_mesh``, ``invalid_params``,
    ``unknown_mesh``, ``queue_full``...), or one of the client's own: ``unreachable`` (no
    answer from the coordinator), ``job_failed``, ``job_cancelled``, ``timeout``.
    ``status`` is the HTTP status when a coordinator answered, else ``None``;
    ``retry_after`` the seconds its ``Retry-After`` header asked for, else ``None``.
    """

    def __init__(
        self,
        code: str,
        message: str,
        status: int | None = None,
        retry_after: float | None = None,
    ) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message
        self.status = status
        self.retry_after = retry_after


class PlanWarning(UserWarning):
    """A warning about a mesh or a plan (scale, repairs, fewer grasps than requested)."""
