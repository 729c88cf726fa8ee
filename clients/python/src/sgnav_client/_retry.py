"""Bounded retries: 429 answers honour ``Retry-After``; lost connections back off.

What is retried, and why it is safe:

* ``session-busy`` and ``too-many-sessions`` (HTTP 429, gRPC ``RESOURCE_EXHAUSTED``):
  the server refused before doing any work. The wait is the server's ``Retry-After``
  (``default_retry_after_s`` when none came, as for in-band gRPC problems), capped at
  ``max_retry_after_s``.
* ``quota-exceeded`` (HTTP 429): the key is over its session or frame-rate quota; retried
  the same way when the server's ``Retry-After`` is within ``max_retry_after_s``, raised at
  once when it is longer (waiting out a long quota is the caller's decision).
* ``storage-unavailable`` (HTTP 503): the server's store did not take the record, so
  nothing was acknowledged and the same request is repeated, with the same wait.
* ``session-owned-elsewhere`` (HTTP 503): in a cluster another node owns the session;
  nothing was done, and the request is repeated the same way (the proxy routes it to the
  owner, or the node takes the session over once the owner's lease runs out).
* :class:`~sgnav_client.errors.SgnavConnectionError` with ``retryable`` set, for
  requests that may be repeated: frames (a re-sent ``seq`` is answered with the same
  decision), reads and deletes. Session creation is not repeated after a lost
  connection, since the first attempt may have created a session.
  The wait doubles from ``backoff_initial_s`` up to ``backoff_max_s``.

Everything else is raised at once.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from .errors import (
    QuotaExceededError,
    SessionBusyError,
    SgnavConnectionError,
    SessionOwnedElsewhereError,
    SgnavError,
    StorageUnavailableError,
    TooManySessionsError,
)

T = TypeVar("T")


@dataclass(frozen=True)
class RetryEvent:
    """Passed to :attr:`RetryPolicy.on_retry` before each wait: ``reason`` is the
    problem slug (``session-busy``, ``too-many-sessions``) or ``connection``;
    ``attempt`` is the number of the attempt that just failed (1 for the first);
    ``seq`` is the frame's sequence number, ``None`` for other requests."""

    reason: str
    attempt: int
    delay_s: float
    seq: int | None
    error: SgnavError


@dataclass(frozen=True)
class RetryPolicy:
    """How many times and how long to retry; see the module docstring.

    ``max_attempts`` counts every attempt, the first included (1 disables retries).
    ``on_retry`` is called with a :class:`RetryEvent` before each wait.
    ``sleep`` is the wait function (``time.sleep``); tests may replace it.
    """

    max_attempts: int = 5
    default_retry_after_s: float = 1.0
    max_retry_after_s: float = 30.0
    backoff_initial_s: float = 0.1
    backoff_max_s: float = 2.0
    on_retry: Callable[[RetryEvent], None] | None = None
    sleep: Callable[[float], None] = time.sleep

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError("max_attempts must be at least 1")


def run(
    call: Callable[[], T],
    policy: RetryPolicy,
    *,
    seq: int | None = None,
    retry_connection: bool = True,
) -> T:
    """Runs ``call`` until it returns, retrying as :class:`RetryPolicy` allows; the last
    error is raised when attempts run out."""
    backoff_s = policy.backoff_initial_s
    attempt = 1
    while True:
        try:
            return call()
        except (
            SessionBusyError,
            TooManySessionsError,
            QuotaExceededError,
            StorageUnavailableError,
            SessionOwnedElsewhereError,
        ) as e:
            if attempt >= policy.max_attempts:
                raise
            given = e.retry_after_s if e.retry_after_s is not None else policy.default_retry_after_s
            if isinstance(e, QuotaExceededError) and given > policy.max_retry_after_s:
                raise
            delay_s = min(max(given, 0.0), policy.max_retry_after_s)
            reason = e.slug
            error: SgnavError = e
        except SgnavConnectionError as e:
            if not (retry_connection and e.retryable) or attempt >= policy.max_attempts:
                raise
            delay_s = backoff_s
            backoff_s = min(backoff_s * 2.0, policy.backoff_max_s)
            reason = "connection"
            error = e
        if policy.on_retry is not None:
            policy.on_retry(RetryEvent(reason, attempt, delay_s, seq, error))
        policy.sleep(delay_s)
        attempt += 1
