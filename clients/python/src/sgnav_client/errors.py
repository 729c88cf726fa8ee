"""Exceptions raised by the client.

Every exception this package raises derives from :class:`SgnavError`:

* :class:`ProblemError` and its subclasses: the server answered with an RFC 9457 problem
  (HTTP ``application/problem+json``, a gRPC status with ``sgnav-problem-type`` metadata,
  or an in-band ``Problem`` on the ``Navigate`` stream). One subclass per problem type
  ``urn:sgnav:problem:<slug>``; an unknown slug raises :class:`ProblemError` itself.
* :class:`SgnavConnectionError`: no answer at all (connection refused or lost, timeout),
  after the retries allowed by the client's :class:`~sgnav_client.RetryPolicy`.
* :class:`InvalidDetectionError`: a detection failed the client's own checks before
  anything was sent.
"""

from __future__ import annotations

from .types import Problem

PROBLEM_TYPE_PREFIX = "urn:sgnav:problem:"


class SgnavError(Exception):
    """Base class of every exception raised by ``sgnav_client``."""


class SgnavConnectionError(SgnavError):
    """The server could not be reached or did not answer.

    ``retryable`` is true when sending the same request again may succeed (connection
    refused, reset or timed out); the client's retry loop uses it.
    """

    def __init__(self, detail: str, *, retryable: bool = True) -> None:
        super().__init__(detail)
        self.detail = detail
        self.retryable = retryable


class InvalidDetectionError(SgnavError, ValueError):
    """A detection was refused by the client before sending (bad box, mask or score).

    ``field`` names it the way the server would, e.g. ``detections[2].bbox``.
    """

    def __init__(self, field: str, detail: str) -> None:
        super().__init__(f"{field}: {detail}")
        self.field = field
        self.detail = detail


class ProblemError(SgnavError):
    """The server refused a request with an RFC 9457 problem.

    Attributes mirror the problem body: ``status`` (HTTP status, also set for gRPC
    errors from the documented mapping), ``type`` (``urn:sgnav:problem:<slug>``),
    ``slug``, ``title``, ``detail``, ``field`` (JSON path of the offending input, or
    ``None``), ``retry_after_s`` (from ``Retry-After``; ``None`` when not given) and
    ``problem`` (the parsed :class:`~sgnav_client.Problem`).
    """

    slug: str = ""

    def __init__(self, problem: Problem, *, retry_after_s: float | None = None) -> None:
        where = f" (field {problem.field})" if problem.field else ""
        super().__init__(f"{problem.status} {problem.type}: {problem.detail}{where}")
        self.problem = problem
        self.status = problem.status
        self.type = problem.type
        self.title = problem.title
        self.detail = problem.detail
        self.field = problem.field
        self.retry_after_s = retry_after_s


class MalformedRequestError(ProblemError):
    """400 ``malformed-request``: not JSON, wrong types, bad base64, corrupt PNG/JPEG."""

    slug = "malformed-request"


class UnauthenticatedError(ProblemError):
    """401 ``unauthenticated``: no API key, or one the server does not know (pass
    ``api_key=`` to :class:`Client`)."""

    slug = "unauthenticated"


class ForbiddenError(ProblemError):
    """403 ``forbidden``: the key's role, or the session's owner, does not allow this
    (a robot key uses only the sessions it created)."""

    slug = "forbidden"


class SessionNotFoundError(ProblemError):
    """404 ``session-not-found``: unknown or closed session."""

    slug = "session-not-found"


class SnapshotGoneError(ProblemError):
    """404 ``snapshot-gone``: the session exists, but the graph version or map step asked
    for is older than what the server's history still keeps."""

    slug = "snapshot-gone"


class RouteNotFoundError(ProblemError):
    """404 ``route-not-found``: no such HTTP route (wrong base URL or server version)."""

    slug = "route-not-found"


class MethodNotAllowedError(ProblemError):
    """405 ``method-not-allowed``."""

    slug = "method-not-allowed"


class StaleSequenceError(ProblemError):
    """409 ``stale-sequence``: the frame's ``seq`` is older than the last accepted one."""

    slug = "stale-sequence"


class PayloadTooLargeError(ProblemError):
    """413 ``payload-too-large``: the body is above the server's ``max_body_bytes``."""

    slug = "payload-too-large"


class InvalidInputError(ProblemError):
    """422 ``invalid-input``: NaN, non-unit quaternion, size mismatch, unknown encoding."""

    slug = "invalid-input"


class UnsupportedOptionError(ProblemError):
    """422 ``unsupported-option``: a policy or reasoner this server cannot run."""

    slug = "unsupported-option"


class SessionBusyError(ProblemError):
    """429 ``session-busy``: the session's mailbox is full; retried by the client."""

    slug = "session-busy"


class TooManySessionsError(ProblemError):
    """429 ``too-many-sessions``: the server's session limit is reached; retried."""

    slug = "too-many-sessions"


class QuotaExceededError(ProblemError):
    """429 ``quota-exceeded``: the key holds its quota of live sessions, or is over its
    frame rate; ``retry_after_s`` says when the next request fits. Other keys are not
    affected."""

    slug = "quota-exceeded"


class SessionFailedError(ProblemError):
    """500 ``session-failed``: the session's actor crashed; open a new session."""

    slug = "session-failed"


class InternalServerError(ProblemError):
    """500 ``internal``: an error inside the server outside any one session."""

    slug = "internal"


class DrainingError(ProblemError):
    """503 ``draining``: the server is shutting down; use another instance."""

    slug = "draining"


class StorageUnavailableError(ProblemError):
    """503 ``storage-unavailable``: the server's session store did not take the record;
    nothing was acknowledged, so the same request is retried (honouring ``Retry-After``)."""

    slug = "storage-unavailable"


class SessionOwnedElsewhereError(ProblemError):
    """503 ``session-owned-elsewhere``: in a cluster, another node owns the session (its
    lease is running); nothing was done, so the same request is retried (honouring
    ``Retry-After``), and the node takes the session over once the lease runs out."""

    slug = "session-owned-elsewhere"


_BY_SLUG: dict[str, type[ProblemError]] = {
    cls.slug: cls
    for cls in (
        MalformedRequestError,
        UnauthenticatedError,
        ForbiddenError,
        SessionNotFoundError,
        SnapshotGoneError,
        RouteNotFoundError,
        MethodNotAllowedError,
        StaleSequenceError,
        PayloadTooLargeError,
        InvalidInputError,
        UnsupportedOptionError,
        SessionBusyError,
        TooManySessionsError,
        QuotaExceededError,
        SessionFailedError,
        InternalServerError,
        DrainingError,
        StorageUnavailableError,
        SessionOwnedElsewhereError,
    )
}

# HTTP status and title of every documented slug (openapi.yaml), used when a gRPC
# status carries only the type.
SLUG_STATUS: dict[str, tuple[int, str]] = {
    "malformed-request": (400, "Malformed request"),
    "unauthenticated": (401, "Authentication required"),
    "forbidden": (403, "Forbidden"),
    "session-not-found": (404, "Session not found"),
    "snapshot-gone": (404, "Snapshot no longer kept"),
    "route-not-found": (404, "Route not found"),
    "method-not-allowed": (405, "Method not allowed"),
    "stale-sequence": (409, "Stale frame sequence number"),
    "payload-too-large": (413, "Payload too large"),
    "invalid-input": (422, "Invalid input"),
    "unsupported-option": (422, "Unsupported option"),
    "session-busy": (429, "Session busy"),
    "too-many-sessions": (429, "Too many sessions"),
    "quota-exceeded": (429, "Quota exceeded"),
    "session-failed": (500, "Session failed"),
    "internal": (500, "Internal error"),
    "draining": (503, "Server draining"),
    "storage-unavailable": (503, "Storage unavailable"),
    "session-owned-elsewhere": (503, "Session owned by another node"),
}


def slug_of(problem_type: str) -> str:
    """The slug of ``urn:sgnav:problem:<slug>``; ``""`` for any other type."""
    if problem_type.startswith(PROBLEM_TYPE_PREFIX):
        return problem_type[len(PROBLEM_TYPE_PREFIX) :]
    return ""


def problem_error(problem: Problem, *, retry_after_s: float | None = None) -> ProblemError:
    """The exception for ``problem``: the subclass registered for its slug, else
    :class:`ProblemError`."""
    cls = _BY_SLUG.get(slug_of(problem.type), ProblemError)
    return cls(problem, retry_after_s=retry_after_s)


def problem_classes() -> dict[str, type[ProblemError]]:
    """Every documented slug and the exception class it raises (a copy)."""
    return dict(_BY_SLUG)
