"""Typed values of the sgnav contract (``openapi.yaml``), for both transports.

Inputs (what you pass in): :class:`Camera`, :class:`Agent`, :class:`Pose`,
:class:`Detection`, :class:`EncodedImage`.

Outputs (what the server answers): :class:`Decision` with its :class:`Target`,
:class:`Explanation`, :class:`SubgraphExplanation`, :class:`GoalCandidate`,
:class:`FrontierInfo` and :class:`Timings`; :class:`Problem`; :class:`SessionInfo`;
:class:`SceneGraph` with :class:`GraphNode` and :class:`GraphEdge`; :class:`MapImage`.

Parsing is lenient on purpose: ``from_json`` reads the fields it knows, keeps every
other key in ``extra`` (so fields a newer server adds do not break this client), and
fills a missing field with the value protobuf would give it (0, ``""``, empty, or
``None`` for optional ones), which is also what the gRPC transport yields.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from dataclasses import field as dc_field
from typing import Any

import numpy as np
import numpy.typing as npt

from ._fields import JsonObject as JsonObject
from ._fields import Point2 as Point2
from ._fields import Vec3 as Vec3
from ._fields import (
    _extra,
    _float,
    _int,
    _opt_float,
    _opt_int,
    _opt_point2,
    _opt_str,
    _point2,
    _str,
)

# Re-exported: the graph and map values are part of this module's public surface.
from ._graph import GraphEdge as GraphEdge
from ._graph import GraphNode as GraphNode
from ._graph import MapImage as MapImage
from ._graph import SceneGraph as SceneGraph

# ---------------------------------------------------------------------------------------
# Inputs


@dataclass(frozen=True)
class Camera:
    """Pinhole camera of a session: ``width`` x ``height`` pixels and either
    ``hfov_deg`` (horizontal field of view) or ``fx`` (with optional ``fy``, ``cx``,
    ``cy``; the server defaults ``fy = fx`` and the image centre)."""

    width: int
    height: int
    hfov_deg: float | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``Camera`` object of ``openapi.yaml``, unset fields left out."""
        out: dict[str, Any] = {"width": int(self.width), "height": int(self.height)}
        for name in ("fx", "fy", "cx", "cy", "hfov_deg"):
            value = getattr(self, name)
            if value is not None:
                out[name] = float(value)
        return out

    @classmethod
    def from_json(cls, obj: JsonObject) -> Camera:
        return cls(
            width=_int(obj.get("width")),
            height=_int(obj.get("height")),
            hfov_deg=_opt_float(obj.get("hfov_deg")),
            fx=_opt_float(obj.get("fx")),
            fy=_opt_float(obj.get("fy")),
            cx=_opt_float(obj.get("cx")),
            cy=_opt_float(obj.get("cy")),
        )


@dataclass(frozen=True)
class Agent:
    """Per-session body overrides; ``None`` keeps the server's default."""

    height_m: float | None = None
    radius_m: float | None = None
    forward_step_m: float | None = None
    turn_deg: float | None = None
    camera_height_m: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``Agent`` object of ``openapi.yaml``, unset fields left out."""
        return {
            name: float(getattr(self, name))
            for name in ("height_m", "radius_m", "forward_step_m", "turn_deg", "camera_height_m")
            if getattr(self, name) is not None
        }

    @classmethod
    def from_json(cls, obj: JsonObject) -> Agent:
        return cls(
            height_m=_opt_float(obj.get("height_m")),
            radius_m=_opt_float(obj.get("radius_m")),
            forward_step_m=_opt_float(obj.get("forward_step_m")),
            turn_deg=_opt_float(obj.get("turn_deg")),
            camera_height_m=_opt_float(obj.get("camera_height_m")),
        )


@dataclass(frozen=True)
class Pose:
    """Camera-to-world pose: ``position`` ``[x, y, z]`` metres in the z-up world and
    ``orientation`` ``[qx, qy, qz, qw]`` of the OpenCV optical camera frame."""

    position: Vec3
    orientation: tuple[float, float, float, float]

    @classmethod
    def of(cls, value: Pose | JsonObject | Sequence[Sequence[float]]) -> Pose:
        """Accepts a :class:`Pose`, a mapping with ``position`` and ``orientation``, or
        a ``(position, orientation)`` pair."""
        if isinstance(value, Pose):
            return value
        if isinstance(value, Mapping):
            position, orientation = value["position"], value["orientation"]
        else:
            position, orientation = value
        p = tuple(float(c) for c in position)
        q = tuple(float(c) for c in orientation)
        if len(p) != 3 or len(q) != 4:
            raise ValueError("a pose needs a 3-element position and a 4-element orientation")
        return cls(position=(p[0], p[1], p[2]), orientation=(q[0], q[1], q[2], q[3]))

    def rotation_matrix(self) -> npt.NDArray[np.float64]:
        """The 3x3 camera-to-world rotation of ``orientation`` (normalised first)."""
        from ._rotation import matrix_from_xyzw

        return matrix_from_xyzw(self.orientation)


@dataclass(frozen=True)
class EncodedImage:
    """An image already in a wire encoding: depth ``png16_mm``, ``u16_mm``, ``f32_m``;
    RGB ``jpeg``, ``png``, ``rgb8``. ``data`` is the raw payload (not base64)."""

    encoding: str
    data: bytes


@dataclass(frozen=True)
class Detection:
    """A 2D detection: ``label``, ``score`` in [0, 1], and a ``bbox``
    ``[x0, y0, x1, y1]`` in pixels and/or a ``mask`` (a boolean ``(height, width)``
    array, or a COCO uncompressed RLE mapping ``{"size": [h, w], "counts": [...]}``)."""

    label: str
    score: float
    bbox: Sequence[float] | None = None
    mask: npt.NDArray[np.bool_] | JsonObject | None = None


# ---------------------------------------------------------------------------------------
# Outputs


@dataclass(frozen=True)
class Problem:
    """RFC 9457 problem details as the server sends them."""

    type: str
    title: str
    status: int
    detail: str
    field: str | None = None
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset({"type", "title", "status", "detail", "field"})

    @classmethod
    def from_json(cls, obj: JsonObject) -> Problem:
        return cls(
            type=_str(obj.get("type")),
            title=_str(obj.get("title")),
            status=_int(obj.get("status")),
            detail=_str(obj.get("detail")),
            field=_opt_str(obj.get("field")),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class Target:
    """What the decision is heading for: ``kind`` ``frontier``, ``object`` or ``none``."""

    kind: str
    reason: str
    frontier_id: int | None = None
    node_id: str | None = None
    position: Point2 | None = None
    distance_m: float | None = None
    score: float | None = None
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset(
        {"kind", "reason", "frontier_id", "node_id", "position", "distance_m", "score"}
    )

    @classmethod
    def from_json(cls, obj: JsonObject) -> Target:
        return cls(
            kind=_str(obj.get("kind")),
            reason=_str(obj.get("reason")),
            frontier_id=_opt_int(obj.get("frontier_id")),
            node_id=_opt_str(obj.get("node_id")),
            position=_opt_point2(obj.get("position")),
            distance_m=_opt_float(obj.get("distance_m")),
            score=_opt_float(obj.get("score")),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class ReasoningStep:
    """One step of a subgraph's chain of thought: the question and its answer."""

    question: str
    answer: str

    @classmethod
    def from_json(cls, obj: JsonObject) -> ReasoningStep:
        return cls(question=_str(obj.get("question")), answer=_str(obj.get("answer")))


@dataclass(frozen=True)
class SubgraphExplanation:
    """One scene subgraph behind a choice: its centre, members, the reasoned distance,
    the chain of thought's questions and answers (``steps``) and who answered (``llm``
    or ``rule``)."""

    center: str
    nodes: tuple[str, ...]
    edges: tuple[str, ...]
    distance_m: float
    reason: str
    provenance: str
    steps: tuple[ReasoningStep, ...] = ()
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset({"center", "nodes", "edges", "distance_m", "reason", "provenance", "steps"})

    @classmethod
    def from_json(cls, obj: JsonObject) -> SubgraphExplanation:
        return cls(
            center=_str(obj.get("center")),
            nodes=tuple(str(n) for n in obj.get("nodes") or ()),
            edges=tuple(str(e) for e in obj.get("edges") or ()),
            distance_m=_float(obj.get("distance_m")),
            reason=_str(obj.get("reason")),
            provenance=_str(obj.get("provenance")),
            steps=tuple(ReasoningStep.from_json(s) for s in obj.get("steps") or ()),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class Explanation:
    """Why this action: a one-line ``summary`` and up to three subgraphs."""

    summary: str
    subgraphs: tuple[SubgraphExplanation, ...] = ()
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset({"summary", "subgraphs"})

    @classmethod
    def from_json(cls, obj: JsonObject) -> Explanation:
        return cls(
            summary=_str(obj.get("summary")),
            subgraphs=tuple(SubgraphExplanation.from_json(s) for s in obj.get("subgraphs") or ()),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class GoalCandidate:
    """The object currently believed to be the goal, with its re-perception state."""

    node_id: str
    label: str
    credibility: float
    threshold: float
    observations: int
    position: Point2
    distance_m: float
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset(
        {"node_id", "label", "credibility", "threshold", "observations", "position", "distance_m"}
    )

    @classmethod
    def from_json(cls, obj: JsonObject) -> GoalCandidate:
        return cls(
            node_id=_str(obj.get("node_id")),
            label=_str(obj.get("label")),
            credibility=_float(obj.get("credibility")),
            threshold=_float(obj.get("threshold")),
            observations=_int(obj.get("observations")),
            position=_point2(obj.get("position") or (0.0, 0.0)),
            distance_m=_float(obj.get("distance_m")),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class GoalRejection:
    """A goal candidate the navigator gave up on at this frame, and why: ``cause`` is
    ``verification`` (the evidence did not make it credible) or ``unreachable``."""

    node_id: str
    label: str
    position: Point2
    reason: str
    cause: str = "verification"
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset({"node_id", "label", "position", "reason", "cause"})

    @classmethod
    def from_json(cls, obj: JsonObject) -> GoalRejection:
        return cls(
            node_id=_str(obj.get("node_id")),
            label=_str(obj.get("label")),
            position=_point2(obj.get("position") or (0.0, 0.0)),
            reason=_str(obj.get("reason")),
            cause=_str(obj.get("cause") or "verification"),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class FrontierInfo:
    """One frontier cluster considered by the planner."""

    id: int
    position: Point2
    distance_m: float
    score: float
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset({"id", "position", "distance_m", "score"})

    @classmethod
    def from_json(cls, obj: JsonObject) -> FrontierInfo:
        return cls(
            id=_int(obj.get("id")),
            position=_point2(obj.get("position") or (0.0, 0.0)),
            distance_m=_float(obj.get("distance_m")),
            score=_float(obj.get("score")),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class Timings:
    """Server-side milliseconds per stage of one frame (``timings_ms`` in the contract)."""

    decode: float = 0.0
    map: float = 0.0
    graph: float = 0.0
    reason: float = 0.0
    plan: float = 0.0
    total: float = 0.0
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset({"decode", "map", "graph", "reason", "plan", "total"})

    @classmethod
    def from_json(cls, obj: JsonObject) -> Timings:
        return cls(
            decode=_float(obj.get("decode")),
            map=_float(obj.get("map")),
            graph=_float(obj.get("graph")),
            reason=_float(obj.get("reason")),
            plan=_float(obj.get("plan")),
            total=_float(obj.get("total")),
            extra=_extra(obj, cls._KNOWN),
        )


ACTIONS = ("move_forward", "turn_left", "turn_right", "stop")
MODES = ("look_around", "explore", "verify", "approach", "done")


@dataclass(frozen=True)
class Decision:
    """The server's answer to one frame: the next discrete ``action`` (one of
    :data:`ACTIONS`), a ``waypoint`` and ``path`` (world ``[x, y]`` metres) for robots
    that steer themselves, the ``mode``, the ``target``, an ``explanation``, the goal
    candidate if any, the frontiers considered and server-side stage timings."""

    seq: int
    step: int
    action: str
    waypoint: Point2 | None
    path: tuple[Point2, ...]
    mode: str
    target: Target
    explanation: Explanation
    goal_candidate: GoalCandidate | None
    frontiers: tuple[FrontierInfo, ...]
    timings_ms: Timings
    goal_rejections: tuple[GoalRejection, ...] = ()
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset(
        {
            "seq",
            "step",
            "action",
            "waypoint",
            "path",
            "mode",
            "target",
            "explanation",
            "goal_candidate",
            "goal_rejections",
            "frontiers",
            "timings_ms",
        }
    )

    @classmethod
    def from_json(cls, obj: JsonObject) -> Decision:
        gc = obj.get("goal_candidate")
        return cls(
            seq=_int(obj.get("seq")),
            step=_int(obj.get("step")),
            action=_str(obj.get("action")),
            waypoint=_opt_point2(obj.get("waypoint")),
            path=tuple(_point2(p) for p in obj.get("path") or ()),
            mode=_str(obj.get("mode")),
            target=Target.from_json(obj.get("target") or {}),
            explanation=Explanation.from_json(obj.get("explanation") or {}),
            goal_candidate=None if gc is None else GoalCandidate.from_json(gc),
            frontiers=tuple(FrontierInfo.from_json(f) for f in obj.get("frontiers") or ()),
            timings_ms=Timings.from_json(obj.get("timings_ms") or {}),
            goal_rejections=tuple(
                GoalRejection.from_json(r) for r in obj.get("goal_rejections") or ()
            ),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class SessionInfo:
    """A session's public state (``GET /v1/sessions/{id}``).

    ``camera`` and ``agent`` are the resolved values; ``goal_label`` is ``None`` over
    gRPC, whose ``Session`` message does not carry it; ``reasoning`` holds the
    ``ReasoningStats`` counters (over gRPC only ``llm_calls``, ``chains_run`` and
    ``cache_hits``)."""

    session_id: str
    goal: str
    goal_label: str | None
    camera: Camera
    agent: Agent
    options: dict[str, Any]
    state: str
    step: int
    frames: int
    mode: str
    last_seq: int | None
    created_at_s: float
    last_decision_at_s: float | None
    error: str | None
    reasoning: dict[str, Any]
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset(
        {
            "session_id",
            "goal",
            "goal_label",
            "camera",
            "agent",
            "options",
            "state",
            "step",
            "frames",
            "mode",
            "last_seq",
            "created_at_s",
            "last_decision_at_s",
            "error",
            "reasoning",
        }
    )

    @classmethod
    def from_json(cls, obj: JsonObject) -> SessionInfo:
        return cls(
            session_id=_str(obj.get("session_id")),
            goal=_str(obj.get("goal")),
            goal_label=_opt_str(obj.get("goal_label")),
            camera=Camera.from_json(obj.get("camera") or {}),
            agent=Agent.from_json(obj.get("agent") or {}),
            options=dict(obj.get("options") or {}),
            state=_str(obj.get("state")),
            step=_int(obj.get("step")),
            frames=_int(obj.get("frames")),
            mode=_str(obj.get("mode")),
            last_seq=_opt_int(obj.get("last_seq")),
            created_at_s=_float(obj.get("created_at_s")),
            last_decision_at_s=_opt_float(obj.get("last_decision_at_s")),
            error=_opt_str(obj.get("error")),
            reasoning=dict(obj.get("reasoning") or {}),
            extra=_extra(obj, cls._KNOWN),
        )
