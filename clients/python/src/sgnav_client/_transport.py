"""The interface both transports implement, so :class:`~sgnav_client.Session` is the
same over HTTP and gRPC.

Each method makes exactly one attempt and raises a
:class:`~sgnav_client.errors.ProblemError` for a refusal or a
:class:`~sgnav_client.errors.SgnavConnectionError` for a missing answer; retrying is
the caller's job (``_retry.run``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar

from ._encoding import WireFrame
from .types import Agent, Camera, Decision, MapImage, SceneGraph, SessionInfo

P = TypeVar("P")


@dataclass(frozen=True)
class CreateRequest:
    """``CreateSessionRequest``: ``options`` holds the ``Options`` object's keys."""

    goal: str
    camera: Camera
    agent: Agent | None
    options: dict[str, Any]


class FrameChannel(Protocol, Generic[P]):
    """Submits one session's frames. ``prepare`` serialises a frame once; ``submit``
    sends the prepared frame (again, on a retry) and returns its decision."""

    def prepare(self, frame: WireFrame) -> P: ...

    def submit(self, prepared: P, seq: int) -> Decision: ...

    def close(self) -> None: ...


class Transport(Protocol):
    def create_session(self, request: CreateRequest) -> SessionInfo: ...

    def get_session(self, session_id: str) -> SessionInfo: ...

    def list_sessions(self) -> list[SessionInfo]: ...

    def delete_session(self, session_id: str) -> None: ...

    def frames(self, session_id: str) -> FrameChannel[Any]: ...

    def graph(self, session_id: str) -> SceneGraph: ...

    def map_image(self, session_id: str) -> MapImage: ...

    def close(self) -> None: ...
