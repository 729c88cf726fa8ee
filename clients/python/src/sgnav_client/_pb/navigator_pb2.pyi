from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Camera(_message.Message):
    __slots__ = ("width", "height", "fx", "fy", "cx", "cy", "hfov_deg")
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    FX_FIELD_NUMBER: _ClassVar[int]
    FY_FIELD_NUMBER: _ClassVar[int]
    CX_FIELD_NUMBER: _ClassVar[int]
    CY_FIELD_NUMBER: _ClassVar[int]
    HFOV_DEG_FIELD_NUMBER: _ClassVar[int]
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    hfov_deg: float
    def __init__(self, width: _Optional[int] = ..., height: _Optional[int] = ..., fx: _Optional[float] = ..., fy: _Optional[float] = ..., cx: _Optional[float] = ..., cy: _Optional[float] = ..., hfov_deg: _Optional[float] = ...) -> None: ...

class Agent(_message.Message):
    __slots__ = ("height_m", "radius_m", "forward_step_m", "turn_deg", "camera_height_m")
    HEIGHT_M_FIELD_NUMBER: _ClassVar[int]
    RADIUS_M_FIELD_NUMBER: _ClassVar[int]
    FORWARD_STEP_M_FIELD_NUMBER: _ClassVar[int]
    TURN_DEG_FIELD_NUMBER: _ClassVar[int]
    CAMERA_HEIGHT_M_FIELD_NUMBER: _ClassVar[int]
    height_m: float
    radius_m: float
    forward_step_m: float
    turn_deg: float
    camera_height_m: float
    def __init__(self, height_m: _Optional[float] = ..., radius_m: _Optional[float] = ..., forward_step_m: _Optional[float] = ..., turn_deg: _Optional[float] = ..., camera_height_m: _Optional[float] = ...) -> None: ...

class SessionOptions(_message.Message):
    __slots__ = ("policy", "reasoner", "seed", "max_steps", "success_distance_m", "sync_llm")
    POLICY_FIELD_NUMBER: _ClassVar[int]
    REASONER_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    MAX_STEPS_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    SYNC_LLM_FIELD_NUMBER: _ClassVar[int]
    policy: str
    reasoner: str
    seed: int
    max_steps: int
    success_distance_m: float
    sync_llm: bool
    def __init__(self, policy: _Optional[str] = ..., reasoner: _Optional[str] = ..., seed: _Optional[int] = ..., max_steps: _Optional[int] = ..., success_distance_m: _Optional[float] = ..., sync_llm: _Optional[bool] = ...) -> None: ...

class CreateSessionRequest(_message.Message):
    __slots__ = ("goal", "camera", "agent", "options")
    GOAL_FIELD_NUMBER: _ClassVar[int]
    CAMERA_FIELD_NUMBER: _ClassVar[int]
    AGENT_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    goal: str
    camera: Camera
    agent: Agent
    options: SessionOptions
    def __init__(self, goal: _Optional[str] = ..., camera: _Optional[_Union[Camera, _Mapping]] = ..., agent: _Optional[_Union[Agent, _Mapping]] = ..., options: _Optional[_Union[SessionOptions, _Mapping]] = ...) -> None: ...

class Session(_message.Message):
    __slots__ = ("session_id", "goal", "camera", "agent", "options", "state", "step", "mode", "last_seq", "created_at_s", "last_decision_at_s", "error", "frames", "llm_calls", "reasoning_chains", "reasoning_cache_hits", "goal_label", "reasoning", "outcome", "close_reason", "closed_at_s", "owner")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    GOAL_FIELD_NUMBER: _ClassVar[int]
    CAMERA_FIELD_NUMBER: _ClassVar[int]
    AGENT_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    LAST_SEQ_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_S_FIELD_NUMBER: _ClassVar[int]
    LAST_DECISION_AT_S_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    FRAMES_FIELD_NUMBER: _ClassVar[int]
    LLM_CALLS_FIELD_NUMBER: _ClassVar[int]
    REASONING_CHAINS_FIELD_NUMBER: _ClassVar[int]
    REASONING_CACHE_HITS_FIELD_NUMBER: _ClassVar[int]
    GOAL_LABEL_FIELD_NUMBER: _ClassVar[int]
    REASONING_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    CLOSE_REASON_FIELD_NUMBER: _ClassVar[int]
    CLOSED_AT_S_FIELD_NUMBER: _ClassVar[int]
    OWNER_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    goal: str
    camera: Camera
    agent: Agent
    options: SessionOptions
    state: str
    step: int
    mode: str
    last_seq: int
    created_at_s: float
    last_decision_at_s: float
    error: str
    frames: int
    llm_calls: int
    reasoning_chains: int
    reasoning_cache_hits: int
    goal_label: str
    reasoning: ReasoningStats
    outcome: str
    close_reason: str
    closed_at_s: float
    owner: str
    def __init__(self, session_id: _Optional[str] = ..., goal: _Optional[str] = ..., camera: _Optional[_Union[Camera, _Mapping]] = ..., agent: _Optional[_Union[Agent, _Mapping]] = ..., options: _Optional[_Union[SessionOptions, _Mapping]] = ..., state: _Optional[str] = ..., step: _Optional[int] = ..., mode: _Optional[str] = ..., last_seq: _Optional[int] = ..., created_at_s: _Optional[float] = ..., last_decision_at_s: _Optional[float] = ..., error: _Optional[str] = ..., frames: _Optional[int] = ..., llm_calls: _Optional[int] = ..., reasoning_chains: _Optional[int] = ..., reasoning_cache_hits: _Optional[int] = ..., goal_label: _Optional[str] = ..., reasoning: _Optional[_Union[ReasoningStats, _Mapping]] = ..., outcome: _Optional[str] = ..., close_reason: _Optional[str] = ..., closed_at_s: _Optional[float] = ..., owner: _Optional[str] = ...) -> None: ...

class ReasoningStats(_message.Message):
    __slots__ = ("llm_calls", "llm_questions", "llm_answered", "llm_cache_hits", "llm_failed", "llm_fallbacks", "llm_stand_in_scores", "uncached_protocol_requests", "chains_run", "cache_hits", "cache_hit_rate")
    LLM_CALLS_FIELD_NUMBER: _ClassVar[int]
    LLM_QUESTIONS_FIELD_NUMBER: _ClassVar[int]
    LLM_ANSWERED_FIELD_NUMBER: _ClassVar[int]
    LLM_CACHE_HITS_FIELD_NUMBER: _ClassVar[int]
    LLM_FAILED_FIELD_NUMBER: _ClassVar[int]
    LLM_FALLBACKS_FIELD_NUMBER: _ClassVar[int]
    LLM_STAND_IN_SCORES_FIELD_NUMBER: _ClassVar[int]
    UNCACHED_PROTOCOL_REQUESTS_FIELD_NUMBER: _ClassVar[int]
    CHAINS_RUN_FIELD_NUMBER: _ClassVar[int]
    CACHE_HITS_FIELD_NUMBER: _ClassVar[int]
    CACHE_HIT_RATE_FIELD_NUMBER: _ClassVar[int]
    llm_calls: int
    llm_questions: int
    llm_answered: int
    llm_cache_hits: int
    llm_failed: int
    llm_fallbacks: int
    llm_stand_in_scores: int
    uncached_protocol_requests: int
    chains_run: int
    cache_hits: int
    cache_hit_rate: float
    def __init__(self, llm_calls: _Optional[int] = ..., llm_questions: _Optional[int] = ..., llm_answered: _Optional[int] = ..., llm_cache_hits: _Optional[int] = ..., llm_failed: _Optional[int] = ..., llm_fallbacks: _Optional[int] = ..., llm_stand_in_scores: _Optional[int] = ..., uncached_protocol_requests: _Optional[int] = ..., chains_run: _Optional[int] = ..., cache_hits: _Optional[int] = ..., cache_hit_rate: _Optional[float] = ...) -> None: ...

class GetSessionRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class ListSessionsRequest(_message.Message):
    __slots__ = ("include_recent",)
    INCLUDE_RECENT_FIELD_NUMBER: _ClassVar[int]
    include_recent: bool
    def __init__(self, include_recent: _Optional[bool] = ...) -> None: ...

class ListSessionsResponse(_message.Message):
    __slots__ = ("sessions",)
    SESSIONS_FIELD_NUMBER: _ClassVar[int]
    sessions: _containers.RepeatedCompositeFieldContainer[Session]
    def __init__(self, sessions: _Optional[_Iterable[_Union[Session, _Mapping]]] = ...) -> None: ...

class DeleteSessionRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class DeleteSessionResponse(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class Pose(_message.Message):
    __slots__ = ("position", "orientation")
    POSITION_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_FIELD_NUMBER: _ClassVar[int]
    position: _containers.RepeatedScalarFieldContainer[float]
    orientation: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, position: _Optional[_Iterable[float]] = ..., orientation: _Optional[_Iterable[float]] = ...) -> None: ...

class Image(_message.Message):
    __slots__ = ("encoding", "data")
    ENCODING_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    encoding: str
    data: bytes
    def __init__(self, encoding: _Optional[str] = ..., data: _Optional[bytes] = ...) -> None: ...

class Mask(_message.Message):
    __slots__ = ("size", "counts")
    SIZE_FIELD_NUMBER: _ClassVar[int]
    COUNTS_FIELD_NUMBER: _ClassVar[int]
    size: _containers.RepeatedScalarFieldContainer[int]
    counts: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, size: _Optional[_Iterable[int]] = ..., counts: _Optional[_Iterable[int]] = ...) -> None: ...

class Detection(_message.Message):
    __slots__ = ("label", "score", "bbox", "mask")
    LABEL_FIELD_NUMBER: _ClassVar[int]
    SCORE_FIELD_NUMBER: _ClassVar[int]
    BBOX_FIELD_NUMBER: _ClassVar[int]
    MASK_FIELD_NUMBER: _ClassVar[int]
    label: str
    score: float
    bbox: _containers.RepeatedScalarFieldContainer[float]
    mask: Mask
    def __init__(self, label: _Optional[str] = ..., score: _Optional[float] = ..., bbox: _Optional[_Iterable[float]] = ..., mask: _Optional[_Union[Mask, _Mapping]] = ...) -> None: ...

class Frame(_message.Message):
    __slots__ = ("seq", "timestamp_s", "pose", "depth", "rgb", "detections")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    TIMESTAMP_S_FIELD_NUMBER: _ClassVar[int]
    POSE_FIELD_NUMBER: _ClassVar[int]
    DEPTH_FIELD_NUMBER: _ClassVar[int]
    RGB_FIELD_NUMBER: _ClassVar[int]
    DETECTIONS_FIELD_NUMBER: _ClassVar[int]
    seq: int
    timestamp_s: float
    pose: Pose
    depth: Image
    rgb: Image
    detections: _containers.RepeatedCompositeFieldContainer[Detection]
    def __init__(self, seq: _Optional[int] = ..., timestamp_s: _Optional[float] = ..., pose: _Optional[_Union[Pose, _Mapping]] = ..., depth: _Optional[_Union[Image, _Mapping]] = ..., rgb: _Optional[_Union[Image, _Mapping]] = ..., detections: _Optional[_Iterable[_Union[Detection, _Mapping]]] = ...) -> None: ...

class SubmitFrameRequest(_message.Message):
    __slots__ = ("session_id", "frame")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    frame: Frame
    def __init__(self, session_id: _Optional[str] = ..., frame: _Optional[_Union[Frame, _Mapping]] = ...) -> None: ...

class Point2(_message.Message):
    __slots__ = ("x", "y")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ...) -> None: ...

class Target(_message.Message):
    __slots__ = ("kind", "frontier_id", "position", "distance_m", "score", "reason", "node_id")
    KIND_FIELD_NUMBER: _ClassVar[int]
    FRONTIER_ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    SCORE_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    NODE_ID_FIELD_NUMBER: _ClassVar[int]
    kind: str
    frontier_id: int
    position: Point2
    distance_m: float
    score: float
    reason: str
    node_id: str
    def __init__(self, kind: _Optional[str] = ..., frontier_id: _Optional[int] = ..., position: _Optional[_Union[Point2, _Mapping]] = ..., distance_m: _Optional[float] = ..., score: _Optional[float] = ..., reason: _Optional[str] = ..., node_id: _Optional[str] = ...) -> None: ...

class SubgraphExplanation(_message.Message):
    __slots__ = ("center", "nodes", "edges", "distance_m", "reason", "provenance", "steps")
    CENTER_FIELD_NUMBER: _ClassVar[int]
    NODES_FIELD_NUMBER: _ClassVar[int]
    EDGES_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    PROVENANCE_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    center: str
    nodes: _containers.RepeatedScalarFieldContainer[str]
    edges: _containers.RepeatedScalarFieldContainer[str]
    distance_m: float
    reason: str
    provenance: str
    steps: _containers.RepeatedCompositeFieldContainer[ReasoningStep]
    def __init__(self, center: _Optional[str] = ..., nodes: _Optional[_Iterable[str]] = ..., edges: _Optional[_Iterable[str]] = ..., distance_m: _Optional[float] = ..., reason: _Optional[str] = ..., provenance: _Optional[str] = ..., steps: _Optional[_Iterable[_Union[ReasoningStep, _Mapping]]] = ...) -> None: ...

class ReasoningStep(_message.Message):
    __slots__ = ("question", "answer")
    QUESTION_FIELD_NUMBER: _ClassVar[int]
    ANSWER_FIELD_NUMBER: _ClassVar[int]
    question: str
    answer: str
    def __init__(self, question: _Optional[str] = ..., answer: _Optional[str] = ...) -> None: ...

class Explanation(_message.Message):
    __slots__ = ("summary", "subgraphs")
    SUMMARY_FIELD_NUMBER: _ClassVar[int]
    SUBGRAPHS_FIELD_NUMBER: _ClassVar[int]
    summary: str
    subgraphs: _containers.RepeatedCompositeFieldContainer[SubgraphExplanation]
    def __init__(self, summary: _Optional[str] = ..., subgraphs: _Optional[_Iterable[_Union[SubgraphExplanation, _Mapping]]] = ...) -> None: ...

class GoalCandidate(_message.Message):
    __slots__ = ("node_id", "label", "credibility", "threshold", "observations", "position", "distance_m")
    NODE_ID_FIELD_NUMBER: _ClassVar[int]
    LABEL_FIELD_NUMBER: _ClassVar[int]
    CREDIBILITY_FIELD_NUMBER: _ClassVar[int]
    THRESHOLD_FIELD_NUMBER: _ClassVar[int]
    OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    node_id: str
    label: str
    credibility: float
    threshold: float
    observations: int
    position: Point2
    distance_m: float
    def __init__(self, node_id: _Optional[str] = ..., label: _Optional[str] = ..., credibility: _Optional[float] = ..., threshold: _Optional[float] = ..., observations: _Optional[int] = ..., position: _Optional[_Union[Point2, _Mapping]] = ..., distance_m: _Optional[float] = ...) -> None: ...

class GoalRejection(_message.Message):
    __slots__ = ("node_id", "label", "position", "reason", "cause")
    NODE_ID_FIELD_NUMBER: _ClassVar[int]
    LABEL_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    CAUSE_FIELD_NUMBER: _ClassVar[int]
    node_id: str
    label: str
    position: Point2
    reason: str
    cause: str
    def __init__(self, node_id: _Optional[str] = ..., label: _Optional[str] = ..., position: _Optional[_Union[Point2, _Mapping]] = ..., reason: _Optional[str] = ..., cause: _Optional[str] = ...) -> None: ...

class FrontierInfo(_message.Message):
    __slots__ = ("id", "position", "distance_m", "score")
    ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    SCORE_FIELD_NUMBER: _ClassVar[int]
    id: int
    position: Point2
    distance_m: float
    score: float
    def __init__(self, id: _Optional[int] = ..., position: _Optional[_Union[Point2, _Mapping]] = ..., distance_m: _Optional[float] = ..., score: _Optional[float] = ...) -> None: ...

class Timings(_message.Message):
    __slots__ = ("decode", "map", "plan", "total", "graph", "reason")
    DECODE_FIELD_NUMBER: _ClassVar[int]
    MAP_FIELD_NUMBER: _ClassVar[int]
    PLAN_FIELD_NUMBER: _ClassVar[int]
    TOTAL_FIELD_NUMBER: _ClassVar[int]
    GRAPH_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    decode: float
    map: float
    plan: float
    total: float
    graph: float
    reason: float
    def __init__(self, decode: _Optional[float] = ..., map: _Optional[float] = ..., plan: _Optional[float] = ..., total: _Optional[float] = ..., graph: _Optional[float] = ..., reason: _Optional[float] = ...) -> None: ...

class Decision(_message.Message):
    __slots__ = ("seq", "step", "action", "waypoint", "path", "mode", "target", "explanation", "goal_candidate", "timings_ms", "frontiers", "goal_rejections")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    WAYPOINT_FIELD_NUMBER: _ClassVar[int]
    PATH_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    EXPLANATION_FIELD_NUMBER: _ClassVar[int]
    GOAL_CANDIDATE_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_MS_FIELD_NUMBER: _ClassVar[int]
    FRONTIERS_FIELD_NUMBER: _ClassVar[int]
    GOAL_REJECTIONS_FIELD_NUMBER: _ClassVar[int]
    seq: int
    step: int
    action: str
    waypoint: Point2
    path: _containers.RepeatedCompositeFieldContainer[Point2]
    mode: str
    target: Target
    explanation: Explanation
    goal_candidate: GoalCandidate
    timings_ms: Timings
    frontiers: _containers.RepeatedCompositeFieldContainer[FrontierInfo]
    goal_rejections: _containers.RepeatedCompositeFieldContainer[GoalRejection]
    def __init__(self, seq: _Optional[int] = ..., step: _Optional[int] = ..., action: _Optional[str] = ..., waypoint: _Optional[_Union[Point2, _Mapping]] = ..., path: _Optional[_Iterable[_Union[Point2, _Mapping]]] = ..., mode: _Optional[str] = ..., target: _Optional[_Union[Target, _Mapping]] = ..., explanation: _Optional[_Union[Explanation, _Mapping]] = ..., goal_candidate: _Optional[_Union[GoalCandidate, _Mapping]] = ..., timings_ms: _Optional[_Union[Timings, _Mapping]] = ..., frontiers: _Optional[_Iterable[_Union[FrontierInfo, _Mapping]]] = ..., goal_rejections: _Optional[_Iterable[_Union[GoalRejection, _Mapping]]] = ...) -> None: ...

class Vec3(_message.Message):
    __slots__ = ("x", "y", "z")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class Box3(_message.Message):
    __slots__ = ("min", "max")
    MIN_FIELD_NUMBER: _ClassVar[int]
    MAX_FIELD_NUMBER: _ClassVar[int]
    min: Vec3
    max: Vec3
    def __init__(self, min: _Optional[_Union[Vec3, _Mapping]] = ..., max: _Optional[_Union[Vec3, _Mapping]] = ...) -> None: ...

class LabelCount(_message.Message):
    __slots__ = ("label", "count")
    LABEL_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    label: str
    count: int
    def __init__(self, label: _Optional[str] = ..., count: _Optional[int] = ...) -> None: ...

class GraphNode(_message.Message):
    __slots__ = ("id", "kind", "label", "confidence", "position", "bbox", "observations", "label_histogram")
    ID_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    LABEL_FIELD_NUMBER: _ClassVar[int]
    CONFIDENCE_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    BBOX_FIELD_NUMBER: _ClassVar[int]
    OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    LABEL_HISTOGRAM_FIELD_NUMBER: _ClassVar[int]
    id: str
    kind: str
    label: str
    confidence: float
    position: Vec3
    bbox: Box3
    observations: int
    label_histogram: _containers.RepeatedCompositeFieldContainer[LabelCount]
    def __init__(self, id: _Optional[str] = ..., kind: _Optional[str] = ..., label: _Optional[str] = ..., confidence: _Optional[float] = ..., position: _Optional[_Union[Vec3, _Mapping]] = ..., bbox: _Optional[_Union[Box3, _Mapping]] = ..., observations: _Optional[int] = ..., label_histogram: _Optional[_Iterable[_Union[LabelCount, _Mapping]]] = ...) -> None: ...

class GraphEdge(_message.Message):
    __slots__ = ("source", "target", "kind", "relation", "range", "provenance")
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    RELATION_FIELD_NUMBER: _ClassVar[int]
    RANGE_FIELD_NUMBER: _ClassVar[int]
    PROVENANCE_FIELD_NUMBER: _ClassVar[int]
    source: str
    target: str
    kind: str
    relation: str
    range: str
    provenance: str
    def __init__(self, source: _Optional[str] = ..., target: _Optional[str] = ..., kind: _Optional[str] = ..., relation: _Optional[str] = ..., range: _Optional[str] = ..., provenance: _Optional[str] = ...) -> None: ...

class SceneGraph(_message.Message):
    __slots__ = ("session_id", "version", "nodes", "edges")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    NODES_FIELD_NUMBER: _ClassVar[int]
    EDGES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    version: int
    nodes: _containers.RepeatedCompositeFieldContainer[GraphNode]
    edges: _containers.RepeatedCompositeFieldContainer[GraphEdge]
    def __init__(self, session_id: _Optional[str] = ..., version: _Optional[int] = ..., nodes: _Optional[_Iterable[_Union[GraphNode, _Mapping]]] = ..., edges: _Optional[_Iterable[_Union[GraphEdge, _Mapping]]] = ...) -> None: ...

class GetGraphRequest(_message.Message):
    __slots__ = ("session_id", "version")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    version: int
    def __init__(self, session_id: _Optional[str] = ..., version: _Optional[int] = ...) -> None: ...

class ListDecisionsRequest(_message.Message):
    __slots__ = ("session_id", "after_seq", "limit")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    AFTER_SEQ_FIELD_NUMBER: _ClassVar[int]
    LIMIT_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    after_seq: int
    limit: int
    def __init__(self, session_id: _Optional[str] = ..., after_seq: _Optional[int] = ..., limit: _Optional[int] = ...) -> None: ...

class DecisionRecord(_message.Message):
    __slots__ = ("decided_at_s", "graph_version", "decision", "position", "heading_rad")
    DECIDED_AT_S_FIELD_NUMBER: _ClassVar[int]
    GRAPH_VERSION_FIELD_NUMBER: _ClassVar[int]
    DECISION_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    HEADING_RAD_FIELD_NUMBER: _ClassVar[int]
    decided_at_s: float
    graph_version: int
    decision: Decision
    position: _containers.RepeatedScalarFieldContainer[float]
    heading_rad: float
    def __init__(self, decided_at_s: _Optional[float] = ..., graph_version: _Optional[int] = ..., decision: _Optional[_Union[Decision, _Mapping]] = ..., position: _Optional[_Iterable[float]] = ..., heading_rad: _Optional[float] = ...) -> None: ...

class ListDecisionsResponse(_message.Message):
    __slots__ = ("session", "decisions", "next_after_seq", "dropped")
    SESSION_FIELD_NUMBER: _ClassVar[int]
    DECISIONS_FIELD_NUMBER: _ClassVar[int]
    NEXT_AFTER_SEQ_FIELD_NUMBER: _ClassVar[int]
    DROPPED_FIELD_NUMBER: _ClassVar[int]
    session: Session
    decisions: _containers.RepeatedCompositeFieldContainer[DecisionRecord]
    next_after_seq: int
    dropped: int
    def __init__(self, session: _Optional[_Union[Session, _Mapping]] = ..., decisions: _Optional[_Iterable[_Union[DecisionRecord, _Mapping]]] = ..., next_after_seq: _Optional[int] = ..., dropped: _Optional[int] = ...) -> None: ...

class GetMapRequest(_message.Message):
    __slots__ = ("session_id", "step")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    step: int
    def __init__(self, session_id: _Optional[str] = ..., step: _Optional[int] = ...) -> None: ...

class MapImage(_message.Message):
    __slots__ = ("content_type", "data", "origin_x_m", "origin_y_m", "cell_m", "step")
    CONTENT_TYPE_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_X_M_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_Y_M_FIELD_NUMBER: _ClassVar[int]
    CELL_M_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    content_type: str
    data: bytes
    origin_x_m: float
    origin_y_m: float
    cell_m: float
    step: int
    def __init__(self, content_type: _Optional[str] = ..., data: _Optional[bytes] = ..., origin_x_m: _Optional[float] = ..., origin_y_m: _Optional[float] = ..., cell_m: _Optional[float] = ..., step: _Optional[int] = ...) -> None: ...

class Problem(_message.Message):
    __slots__ = ("type", "title", "status", "detail", "field")
    TYPE_FIELD_NUMBER: _ClassVar[int]
    TITLE_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    FIELD_FIELD_NUMBER: _ClassVar[int]
    type: str
    title: str
    status: int
    detail: str
    field: str
    def __init__(self, type: _Optional[str] = ..., title: _Optional[str] = ..., status: _Optional[int] = ..., detail: _Optional[str] = ..., field: _Optional[str] = ...) -> None: ...

class NavigateRequest(_message.Message):
    __slots__ = ("session_id", "frame")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    frame: Frame
    def __init__(self, session_id: _Optional[str] = ..., frame: _Optional[_Union[Frame, _Mapping]] = ...) -> None: ...

class NavigateResponse(_message.Message):
    __slots__ = ("seq", "decision", "problem")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    DECISION_FIELD_NUMBER: _ClassVar[int]
    PROBLEM_FIELD_NUMBER: _ClassVar[int]
    seq: int
    decision: Decision
    problem: Problem
    def __init__(self, seq: _Optional[int] = ..., decision: _Optional[_Union[Decision, _Mapping]] = ..., problem: _Optional[_Union[Problem, _Mapping]] = ...) -> None: ...
