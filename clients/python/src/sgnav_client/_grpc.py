"""The gRPC transport (``sgnav.v1.Navigator``): unary calls for sessions, graph and map,
and one bidirectional ``Navigate`` stream per session for frames.

Frames on a stream are answered in order, one at a time, so a session's ``submit``
calls are serialised: each writes one frame and waits for the response with its
``seq``. When the stream breaks (connection lost, server gone) the attempt fails with
a retryable :class:`~sgnav_client.errors.SgnavConnectionError` and the next attempt
opens a new stream and re-sends the same frame, which the server answers with the
same decision if it had already processed it. When a stream ends cleanly without
answering (the server does that when it drains or when a frame is above its message
limit), the frame is sent once more with unary ``SubmitFrame``, whose status says why.

Every call about one session carries its id in the ``sgnav-session-id`` metadata, which
a cluster's proxy routes on (deploy/README.md).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator, Sequence
from typing import Any

import grpc

from . import _png
from ._encoding import WireFrame
from ._pb import navigator_pb2 as pb
from ._pb import navigator_pb2_grpc as pb_grpc
from ._transport import CreateRequest
from .errors import (
    SLUG_STATUS,
    SgnavConnectionError,
    SgnavError,
    problem_error,
    slug_of,
)
from .types import (
    Agent,
    Camera,
    Decision,
    Explanation,
    FrontierInfo,
    GoalCandidate,
    GoalRejection,
    GraphEdge,
    GraphNode,
    MapImage,
    Point2,
    Problem,
    ReasoningStep,
    SceneGraph,
    SessionInfo,
    SubgraphExplanation,
    Target,
    Timings,
)

# The metadata a call about one session carries its id in: a cluster's proxy
# (deploy/haproxy) hashes on it, so the call reaches the node that holds the session.
SESSION_ID_METADATA = "sgnav-session-id"

# HTTP status for a gRPC code when the status carries no sgnav problem type.
_CODE_STATUS = {
    grpc.StatusCode.INVALID_ARGUMENT: 400,
    grpc.StatusCode.FAILED_PRECONDITION: 400,
    grpc.StatusCode.OUT_OF_RANGE: 413,
    grpc.StatusCode.UNAUTHENTICATED: 401,
    grpc.StatusCode.PERMISSION_DENIED: 403,
    grpc.StatusCode.NOT_FOUND: 404,
    grpc.StatusCode.ALREADY_EXISTS: 409,
    grpc.StatusCode.ABORTED: 409,
    grpc.StatusCode.RESOURCE_EXHAUSTED: 429,
    grpc.StatusCode.UNIMPLEMENTED: 501,
    grpc.StatusCode.UNKNOWN: 500,
    grpc.StatusCode.INTERNAL: 500,
    grpc.StatusCode.DATA_LOSS: 500,
}
# No answer from the server: worth another attempt.
_TRANSIENT = {
    grpc.StatusCode.UNAVAILABLE,
    grpc.StatusCode.DEADLINE_EXCEEDED,
    grpc.StatusCode.CANCELLED,
}
_SESSION_OPTIONS = frozenset(
    {"policy", "reasoner", "seed", "max_steps", "success_distance_m", "sync_llm"}
)


def status_error(error: grpc.RpcError, what: str) -> SgnavError:
    """The exception for a failed call: the sgnav problem named by the
    ``sgnav-problem-type`` metadata; else by status code a
    :class:`~sgnav_client.errors.PayloadTooLargeError` for ``OUT_OF_RANGE`` (the
    server's message limit), a retryable connection error for ``UNAVAILABLE``,
    ``DEADLINE_EXCEEDED`` and ``CANCELLED``, and a generic problem otherwise."""
    call: Any = error  # the RpcError raised by a call is also its grpc.Call
    code = call.code() if hasattr(call, "code") else grpc.StatusCode.UNKNOWN
    detail = (call.details() if hasattr(call, "details") else None) or str(error)
    metadata = dict(call.trailing_metadata() or ()) if hasattr(call, "trailing_metadata") else {}
    problem_type = metadata.get("sgnav-problem-type")
    retry_after_s: float | None = None
    if "retry-after" in metadata:
        try:
            retry_after_s = float(metadata["retry-after"])
        except ValueError:
            retry_after_s = None
    if problem_type is None:
        if code in _TRANSIENT:
            return SgnavConnectionError(f"{what}: {code.name}: {detail}", retryable=True)
        if code == grpc.StatusCode.OUT_OF_RANGE:
            problem_type = "urn:sgnav:problem:payload-too-large"
    if problem_type is None:
        problem = Problem(
            type="about:blank",
            title=code.name,
            status=_CODE_STATUS.get(code, 500),
            detail=detail,
        )
    else:
        status, title = SLUG_STATUS.get(slug_of(problem_type), (_CODE_STATUS.get(code, 500), code.name))
        problem = Problem(
            type=problem_type,
            title=title,
            status=status,
            detail=detail,
            field=metadata.get("sgnav-problem-field"),
        )
    return problem_error(problem, retry_after_s=retry_after_s)


# ---------------------------------------------------------------------------------------
# Messages to and from the client's types


def _point(p: pb.Point2) -> Point2:
    return (p.x, p.y)


def _opt(msg: Any, name: str) -> Any:
    return getattr(msg, name) if msg.HasField(name) else None


def camera_to_pb(camera: Camera) -> pb.Camera:
    return pb.Camera(**camera.to_json())


def camera_from_pb(c: pb.Camera) -> Camera:
    return Camera(
        width=c.width,
        height=c.height,
        hfov_deg=_opt(c, "hfov_deg"),
        fx=_opt(c, "fx"),
        fy=_opt(c, "fy"),
        cx=_opt(c, "cx"),
        cy=_opt(c, "cy"),
    )


def agent_from_pb(a: pb.Agent) -> Agent:
    return Agent(
        height_m=_opt(a, "height_m"),
        radius_m=_opt(a, "radius_m"),
        forward_step_m=_opt(a, "forward_step_m"),
        turn_deg=_opt(a, "turn_deg"),
        camera_height_m=_opt(a, "camera_height_m"),
    )


def create_to_pb(request: CreateRequest) -> pb.CreateSessionRequest:
    """``CreateSessionRequest``; an option the message has no field for raises
    ``TypeError`` (the HTTP transport would pass it on to the server)."""
    unknown = set(request.options) - _SESSION_OPTIONS
    if unknown:
        raise TypeError(f"options {sorted(unknown)} cannot be sent over gRPC")
    msg = pb.CreateSessionRequest(goal=request.goal, camera=camera_to_pb(request.camera))
    if request.agent is not None:
        msg.agent.CopyFrom(pb.Agent(**request.agent.to_json()))
    if request.options:
        msg.options.CopyFrom(pb.SessionOptions(**request.options))
    return msg


def session_from_pb(s: pb.Session) -> SessionInfo:
    options: dict[str, Any] = {
        name: getattr(s.options, name) for name in sorted(_SESSION_OPTIONS) if s.options.HasField(name)
    }
    return SessionInfo(
        session_id=s.session_id,
        goal=s.goal,
        goal_label=None,
        camera=camera_from_pb(s.camera),
        agent=agent_from_pb(s.agent),
        options=options,
        state=s.state,
        step=s.step,
        frames=s.frames,
        mode=s.mode,
        last_seq=_opt(s, "last_seq"),
        created_at_s=s.created_at_s,
        last_decision_at_s=_opt(s, "last_decision_at_s"),
        error=_opt(s, "error"),
        reasoning={
            "llm_calls": s.llm_calls,
            "chains_run": s.reasoning_chains,
            "cache_hits": s.reasoning_cache_hits,
        },
    )


def decision_from_pb(d: pb.Decision) -> Decision:
    t = d.target
    gc = d.goal_candidate if d.HasField("goal_candidate") else None
    return Decision(
        seq=d.seq,
        step=d.step,
        action=d.action,
        waypoint=_point(d.waypoint) if d.HasField("waypoint") else None,
        path=tuple(_point(p) for p in d.path),
        mode=d.mode,
        target=Target(
            kind=t.kind,
            reason=t.reason,
            frontier_id=_opt(t, "frontier_id"),
            node_id=_opt(t, "node_id"),
            position=_point(t.position) if t.HasField("position") else None,
            distance_m=_opt(t, "distance_m"),
            score=_opt(t, "score"),
        ),
        explanation=Explanation(
            summary=d.explanation.summary,
            subgraphs=tuple(
                SubgraphExplanation(
                    center=s.center,
                    nodes=tuple(s.nodes),
                    edges=tuple(s.edges),
                    distance_m=s.distance_m,
                    reason=s.reason,
                    provenance=s.provenance,
                    steps=tuple(ReasoningStep(question=st.question, answer=st.answer) for st in s.steps),
                )
                for s in d.explanation.subgraphs
            ),
        ),
        goal_candidate=None
        if gc is None
        else GoalCandidate(
            node_id=gc.node_id,
            label=gc.label,
            credibility=gc.credibility,
            threshold=gc.threshold,
            observations=gc.observations,
            position=_point(gc.position),
            distance_m=gc.distance_m,
        ),
        frontiers=tuple(
            FrontierInfo(id=f.id, position=_point(f.position), distance_m=f.distance_m, score=f.score)
            for f in d.frontiers
        ),
        timings_ms=Timings(
            decode=d.timings_ms.decode,
            map=d.timings_ms.map,
            graph=d.timings_ms.graph,
            reason=d.timings_ms.reason,
            plan=d.timings_ms.plan,
            total=d.timings_ms.total,
        ),
        goal_rejections=tuple(
            GoalRejection(
                node_id=r.node_id,
                label=r.label,
                position=_point(r.position),
                reason=r.reason,
                cause=r.cause or "verification",
            )
            for r in d.goal_rejections
        ),
    )


def _vec3(v: pb.Vec3) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def graph_from_pb(g: pb.SceneGraph) -> SceneGraph:
    return SceneGraph(
        session_id=g.session_id,
        version=g.version,
        nodes=tuple(
            GraphNode(
                id=n.id,
                kind=n.kind,
                label=n.label,
                confidence=n.confidence,
                position=_vec3(n.position),
                bbox_min=_vec3(n.bbox.min),
                bbox_max=_vec3(n.bbox.max),
                observations=_opt(n, "observations"),
                label_histogram=tuple((h.label, h.count) for h in n.label_histogram),
            )
            for n in g.nodes
        ),
        edges=tuple(
            GraphEdge(
                source=e.source,
                target=e.target,
                kind=e.kind,
                relation=e.relation,
                range=e.range,
                provenance=e.provenance,
            )
            for e in g.edges
        ),
    )


def problem_from_pb(p: pb.Problem) -> Problem:
    return Problem(
        type=p.type, title=p.title, status=p.status, detail=p.detail, field=_opt(p, "field")
    )


def frame_to_pb(frame: WireFrame) -> pb.Frame:
    msg = pb.Frame(
        seq=frame.seq,
        timestamp_s=frame.timestamp_s,
        pose=pb.Pose(position=frame.position, orientation=frame.orientation),
        depth=pb.Image(encoding=frame.depth.encoding, data=frame.depth.data),
    )
    if frame.rgb is not None:
        msg.rgb.CopyFrom(pb.Image(encoding=frame.rgb.encoding, data=frame.rgb.data))
    for d in frame.detections:
        det = msg.detections.add(label=d.label, score=d.score)
        if d.bbox is not None:
            det.bbox.extend(d.bbox)
        if d.mask is not None:
            det.mask.CopyFrom(pb.Mask(size=d.mask.size, counts=d.mask.counts))
    return msg


# ---------------------------------------------------------------------------------------
# Transport


def channel_options(extra: Sequence[tuple[str, Any]] = ()) -> list[tuple[str, Any]]:
    """Channel arguments: no client-side message limits (the server's
    ``max_body_bytes`` decides) and quick reconnects after a lost connection."""
    return [
        ("grpc.max_send_message_length", -1),
        ("grpc.max_receive_message_length", -1),
        ("grpc.initial_reconnect_backoff_ms", 100),
        ("grpc.min_reconnect_backoff_ms", 100),
        ("grpc.max_reconnect_backoff_ms", 2000),
        *extra,
    ]


class GrpcTransport:
    """One attempt per call; see :mod:`sgnav_client._transport`."""

    def __init__(
        self,
        target: str,
        *,
        secure: bool,
        api_key: str | None,
        timeout_s: float,
        options: Sequence[tuple[str, Any]] = (),
    ) -> None:
        opts = channel_options(options)
        if secure:
            self.channel = grpc.secure_channel(target, grpc.ssl_channel_credentials(), options=opts)
        else:
            self.channel = grpc.insecure_channel(target, options=opts)
        self.stub: Any = pb_grpc.NavigatorStub(self.channel)  # type: ignore[no-untyped-call]
        self.timeout_s = timeout_s
        self.metadata: tuple[tuple[str, str], ...] = (
            (("authorization", f"Bearer {api_key}"),) if api_key is not None else ()
        )

    def session_metadata(self, session_id: str) -> tuple[tuple[str, str], ...]:
        """The call's metadata for one session: with ``sgnav-session-id``, which a
        cluster's proxy hashes on to reach the session's node (deploy/README.md)."""
        return (*self.metadata, (SESSION_ID_METADATA, session_id))

    def unary(self, method: str, request: Any, session_id: str | None = None) -> Any:
        metadata = self.metadata if session_id is None else self.session_metadata(session_id)
        try:
            return getattr(self.stub, method)(request, timeout=self.timeout_s, metadata=metadata)
        except grpc.RpcError as e:
            raise status_error(e, method) from e

    def create_session(self, request: CreateRequest) -> SessionInfo:
        return session_from_pb(self.unary("CreateSession", create_to_pb(request)))

    def get_session(self, session_id: str) -> SessionInfo:
        return session_from_pb(self.unary("GetSession", pb.GetSessionRequest(session_id=session_id), session_id))

    def list_sessions(self) -> list[SessionInfo]:
        resp = self.unary("ListSessions", pb.ListSessionsRequest())
        return [session_from_pb(s) for s in resp.sessions]

    def delete_session(self, session_id: str) -> None:
        self.unary("DeleteSession", pb.DeleteSessionRequest(session_id=session_id), session_id)

    def frames(self, session_id: str) -> GrpcFrames:
        return GrpcFrames(self, session_id)

    def graph(self, session_id: str) -> SceneGraph:
        return graph_from_pb(self.unary("GetGraph", pb.GetGraphRequest(session_id=session_id), session_id))

    def map_image(self, session_id: str) -> MapImage:
        m = self.unary("GetMap", pb.GetMapRequest(session_id=session_id), session_id)
        try:
            image = _png.decode_u8(m.data)
        except ValueError as e:
            raise SgnavError(f"GetMap answer is unusable: {e}") from e
        return MapImage(image=image, origin_x_m=m.origin_x_m, origin_y_m=m.origin_y_m, cell_m=m.cell_m)

    def close(self) -> None:
        self.channel.close()


_END = object()  # the response stream finished without an error


class _Stream:
    """One ``Navigate`` call: requests go in through a queue, a reader thread puts
    every response (then the error or :data:`_END`) into another."""

    def __init__(self, transport: GrpcTransport, session_id: str) -> None:
        self._requests: queue.Queue[pb.NavigateRequest | None] = queue.Queue()
        self.responses: queue.Queue[Any] = queue.Queue()
        self._call: Any = transport.stub.Navigate(
            self._outgoing(), metadata=transport.session_metadata(session_id)
        )
        self._reader = threading.Thread(target=self._read, name="sgnav-navigate-reader", daemon=True)
        self._reader.start()

    def _outgoing(self) -> Iterator[pb.NavigateRequest]:
        while True:
            item = self._requests.get()
            if item is None:
                return
            yield item

    def _read(self) -> None:
        try:
            for response in self._call:
                self.responses.put(response)
        except grpc.RpcError as e:
            self.responses.put(e)
        except Exception as e:  # noqa: BLE001 - handed to the waiting thread
            self.responses.put(e)
        else:
            self.responses.put(_END)

    def send(self, request: pb.NavigateRequest) -> None:
        self._requests.put(request)

    def close(self) -> None:
        self._requests.put(None)
        self._call.cancel()


class GrpcFrames:
    """Frames of one session over its ``Navigate`` stream (see the module docstring)."""

    def __init__(self, transport: GrpcTransport, session_id: str) -> None:
        self._transport = transport
        self._session_id = session_id
        self._lock = threading.Lock()
        self._stream: _Stream | None = None
        self._closed = False

    def prepare(self, frame: WireFrame) -> pb.NavigateRequest:
        return pb.NavigateRequest(session_id=self._session_id, frame=frame_to_pb(frame))

    def _drop_stream(self) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None

    def submit(self, prepared: pb.NavigateRequest, seq: int) -> Decision:
        with self._lock:
            if self._closed:
                raise SgnavError("the frame stream of this session is closed")
            if self._stream is None:
                self._stream = _Stream(self._transport, self._session_id)
            stream = self._stream
            stream.send(prepared)
            while True:
                try:
                    item = stream.responses.get(timeout=self._transport.timeout_s)
                except queue.Empty:
                    self._drop_stream()
                    raise SgnavConnectionError(
                        f"frame {seq}: no answer within {self._transport.timeout_s} s",
                        retryable=True,
                    ) from None
                if isinstance(item, pb.NavigateResponse):
                    if item.seq != seq:
                        continue  # an answer to an earlier frame, given up on
                    if item.HasField("decision"):
                        return decision_from_pb(item.decision)
                    raise problem_error(problem_from_pb(item.problem))
                self._drop_stream()
                if item is _END:
                    return self._submit_unary(prepared)
                if isinstance(item, grpc.RpcError):
                    raise status_error(item, f"Navigate frame {seq}") from item
                raise SgnavConnectionError(f"frame {seq}: stream failed: {item}", retryable=True)

    def _submit_unary(self, prepared: pb.NavigateRequest) -> Decision:
        request = pb.SubmitFrameRequest(session_id=prepared.session_id, frame=prepared.frame)
        decision = self._transport.unary("SubmitFrame", request, prepared.session_id)
        return decision_from_pb(decision)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._drop_stream()
