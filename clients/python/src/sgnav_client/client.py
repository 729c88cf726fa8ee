"""``Client`` (one per server, shared by threads) and ``Session`` (one per robot)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from types import TracebackType
from typing import Any
from urllib.parse import urlsplit

import numpy.typing as npt
import requests

from . import _retry
from ._encoding import DEPTH_ENCODINGS, build_frame
from ._http import HttpTransport
from ._retry import RetryPolicy
from ._transport import CreateRequest, FrameChannel, Transport
from .errors import SessionNotFoundError, SgnavError
from .types import (
    Agent,
    Camera,
    Decision,
    Detection,
    EncodedImage,
    MapImage,
    Pose,
    SceneGraph,
    SessionInfo,
)

TRANSPORTS = ("http", "grpc")


def _camera(value: Camera | Mapping[str, Any]) -> Camera:
    return value if isinstance(value, Camera) else Camera.from_json(value)


def _agent(value: Agent | Mapping[str, Any] | None) -> Agent | None:
    if value is None or isinstance(value, Agent):
        return value
    return Agent.from_json(value)


class Client:
    """A connection to one sgnav server, safe to share between threads.

    ``url`` is the server's base URL, e.g. ``http://127.0.0.1:8080`` (``https://`` for
    TLS); HTTP and gRPC share that port. ``api_key``, when given, is sent as
    ``Authorization: Bearer <key>`` (HTTP) or ``authorization`` metadata (gRPC).
    ``transport`` is ``"http"`` (JSON) or ``"grpc"`` (one ``Navigate`` stream per
    session). ``timeout_s`` bounds every request and every wait for a decision.
    ``retry`` says how 429 answers and lost connections are retried (see
    :class:`RetryPolicy`). ``depth_encoding`` is how ``Session.step`` sends depth:
    ``png16_mm`` (default), ``u16_mm`` or ``f32_m``. ``http_session`` lets you supply
    a configured ``requests.Session`` (proxies, TLS, adapters) for the HTTP transport;
    ``grpc_options`` are extra gRPC channel arguments.
    """

    def __init__(
        self,
        url: str,
        api_key: str | None = None,
        *,
        transport: str = "http",
        timeout_s: float = 30.0,
        retry: RetryPolicy | None = None,
        depth_encoding: str = "png16_mm",
        http_session: requests.Session | None = None,
        grpc_options: Sequence[tuple[str, Any]] = (),
    ) -> None:
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise ValueError(f"url must look like http://host:port, got {url!r}")
        if transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {TRANSPORTS}, got {transport!r}")
        if depth_encoding not in DEPTH_ENCODINGS:
            raise ValueError(f"depth_encoding must be one of {DEPTH_ENCODINGS}")
        self.url = url.rstrip("/")
        self.transport_name = transport
        self.retry = retry if retry is not None else RetryPolicy()
        self.depth_encoding = depth_encoding
        self._transport: Transport
        if transport == "http":
            self._transport = HttpTransport(
                self.url, api_key=api_key, timeout_s=timeout_s, http_session=http_session
            )
        else:
            from ._grpc import GrpcTransport  # grpcio is imported only when used

            port = parts.port or (443 if parts.scheme == "https" else 80)
            self._transport = GrpcTransport(
                f"{parts.hostname}:{port}",
                secure=parts.scheme == "https",
                api_key=api_key,
                timeout_s=timeout_s,
                options=grpc_options,
            )

    def session(
        self,
        goal: str,
        camera: Camera | Mapping[str, Any],
        *,
        agent: Agent | Mapping[str, Any] | None = None,
        **options: Any,
    ) -> Session:
        """Opens a session for one robot and returns it; use it as a context manager
        so it is closed (``DELETE``) at the end.

        ``options`` are the contract's ``Options``: ``policy`` (``fbe``,
        ``random-frontier``, ``sgnav-no-rp``, ``sgnav``), ``reasoner`` (``embedded``,
        ``llm``), ``seed``, ``max_steps``, ``success_distance_m``, ``sync_llm``.
        A ``too-many-sessions`` answer is retried as the retry policy allows.
        """
        request = CreateRequest(
            goal=goal, camera=_camera(camera), agent=_agent(agent), options=dict(options)
        )
        info = _retry.run(
            lambda: self._transport.create_session(request), self.retry, retry_connection=False
        )
        return Session(self, info, next_seq=1)

    def attach(self, session_id: str, *, next_seq: int | None = None) -> Session:
        """A :class:`Session` for a session that already exists on the server (opened
        by another process or client). Its first frame gets ``next_seq``, by default
        one past the server's ``last_seq``. Closing it closes the server session."""
        info = _retry.run(lambda: self._transport.get_session(session_id), self.retry)
        if next_seq is None:
            next_seq = 1 if info.last_seq is None else info.last_seq + 1
        return Session(self, info, next_seq=next_seq)

    def list_sessions(self) -> list[SessionInfo]:
        """Every live session on the server, oldest first."""
        return _retry.run(self._transport.list_sessions, self.retry)

    def close(self) -> None:
        """Closes connections (sessions stay open on the server)."""
        self._transport.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class Session:
    """One robot's navigation session. Create it with :meth:`Client.session`.

    :meth:`step` numbers frames itself: each call takes the next ``seq`` and every
    retry of that call re-sends the same ``seq``, which the server answers with the
    same decision if it already processed it. ``step`` may be called from several
    threads (over HTTP the frames then queue in the session's mailbox; over gRPC they
    take turns on the stream), but the server orders frames by ``seq``: a frame that
    is overtaken by a later one while it waits for a retry is refused as
    ``stale-sequence``. A robot's control loop calls it from one thread.
    """

    def __init__(self, client: Client, info: SessionInfo, *, next_seq: int) -> None:
        self._client = client
        self.session_id = info.session_id
        self.opened = info
        self.camera = info.camera
        self._frames: FrameChannel[Any] = client._transport.frames(info.session_id)
        self._lock = threading.Lock()
        self._next_seq = next_seq
        self._history: dict[int, Decision] = {}
        self._closed = False

    @property
    def next_seq(self) -> int:
        """The ``seq`` the next :meth:`step` will send."""
        with self._lock:
            return self._next_seq

    def step(
        self,
        depth: npt.ArrayLike | EncodedImage,
        pose: Pose | Mapping[str, Any] | Sequence[Sequence[float]],
        detections: Iterable[Detection | Mapping[str, Any]] = (),
        rgb: npt.ArrayLike | EncodedImage | None = None,
        *,
        timestamp_s: float | None = None,
    ) -> Decision:
        """Sends one posed frame and returns the server's decision.

        ``depth`` is a ``(height, width)`` array in metres (float) or millimetres
        (uint16), or an :class:`EncodedImage`. ``pose`` is camera-to-world (see
        :class:`Pose`). ``detections`` are :class:`Detection` values or mappings with
        the same keys; they are checked before anything is sent. ``rgb`` is an
        optional ``(height, width, 3)`` uint8 array or :class:`EncodedImage`.
        ``timestamp_s`` defaults to ``time.time()``.
        """
        if self._closed:
            raise SgnavError(f"session {self.session_id} was closed")
        with self._lock:
            seq = self._next_seq
            self._next_seq += 1
        frame = build_frame(
            seq=seq,
            timestamp_s=time.time() if timestamp_s is None else timestamp_s,
            pose=Pose.of(pose),
            depth=depth,
            detections=detections,
            rgb=rgb,
            width=self.camera.width,
            height=self.camera.height,
            depth_encoding=self._client.depth_encoding,
        )
        prepared = self._frames.prepare(frame)
        decision = _retry.run(
            lambda: self._frames.submit(prepared, seq), self._client.retry, seq=seq
        )
        with self._lock:
            self._history[decision.seq] = decision
        return decision

    def decisions(self) -> list[Decision]:
        """The decisions this ``Session`` object has received, in ``seq`` order, each
        once (a retried frame answered twice counts once).

        This is a client-side record: decisions made for frames sent by another
        process, or before :meth:`Client.attach`, are not in it. The server's own
        history is ``GET /v1/sessions/{id}/decisions`` (gRPC ``ListDecisions``), which
        this client does not read yet.
        """
        with self._lock:
            return [self._history[s] for s in sorted(self._history)]

    def graph(self) -> SceneGraph:
        """The session's current scene graph."""
        return _retry.run(
            lambda: self._client._transport.graph(self.session_id), self._client.retry
        )

    def map(self) -> MapImage:
        """The session's occupancy map: the decoded ``map.png`` with its origin and
        cell size (see :class:`MapImage`)."""
        return _retry.run(
            lambda: self._client._transport.map_image(self.session_id), self._client.retry
        )

    def info(self) -> SessionInfo:
        """The session's state on the server now."""
        return _retry.run(
            lambda: self._client._transport.get_session(self.session_id), self._client.retry
        )

    def close(self) -> None:
        """Closes the session on the server (``DELETE``); a session the server no
        longer has counts as closed. Calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        self._frames.close()
        try:
            _retry.run(
                lambda: self._client._transport.delete_session(self.session_id),
                self._client.retry,
            )
        except SessionNotFoundError:
            pass

    def __enter__(self) -> Session:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.close()
            return
        # Leaving with an exception: that one is what matters; a failed DELETE (say,
        # the server is gone) must not replace it.
        try:
            self.close()
        except SgnavError:
            pass
