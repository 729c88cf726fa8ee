"""Python client for sgnav, the navigation service for robot fleets.

    from sgnav_client import Client, Camera

    client = Client("http://127.0.0.1:8080")            # or transport="grpc"
    with client.session("a bed", Camera(160, 120, hfov_deg=79), policy="fbe") as s:
        decision = s.step(depth_m, pose, detections)

See :class:`Client`, :class:`Session`, :mod:`sgnav_client.adapters` (Habitat,
AI2-THOR, ROS) and :mod:`sgnav_client.errors`.
"""

from ._retry import RetryEvent, RetryPolicy
from .client import Client, Session
from .errors import (
    DrainingError,
    ForbiddenError,
    InternalServerError,
    InvalidDetectionError,
    InvalidInputError,
    MalformedRequestError,
    MethodNotAllowedError,
    PayloadTooLargeError,
    ProblemError,
    QuotaExceededError,
    RouteNotFoundError,
    SessionBusyError,
    SessionFailedError,
    SessionNotFoundError,
    SnapshotGoneError,
    SgnavConnectionError,
    SgnavError,
    SessionOwnedElsewhereError,
    StorageUnavailableError,
    StaleSequenceError,
    TooManySessionsError,
    UnauthenticatedError,
    UnsupportedOptionError,
)
from .types import (
    Agent,
    Camera,
    Decision,
    Detection,
    EncodedImage,
    Explanation,
    FrontierInfo,
    GoalCandidate,
    GoalRejection,
    GraphEdge,
    GraphNode,
    MapImage,
    Pose,
    Problem,
    ReasoningStep,
    SceneGraph,
    SessionInfo,
    SubgraphExplanation,
    Target,
    Timings,
)

__version__ = "0.1.0"

__all__ = [
    "Agent",
    "Camera",
    "Client",
    "Decision",
    "Detection",
    "DrainingError",
    "ForbiddenError",
    "EncodedImage",
    "Explanation",
    "FrontierInfo",
    "GoalCandidate",
    "GoalRejection",
    "GraphEdge",
    "GraphNode",
    "InternalServerError",
    "InvalidDetectionError",
    "InvalidInputError",
    "MalformedRequestError",
    "MapImage",
    "MethodNotAllowedError",
    "PayloadTooLargeError",
    "Pose",
    "Problem",
    "ProblemError",
    "QuotaExceededError",
    "RetryEvent",
    "RetryPolicy",
    "RouteNotFoundError",
    "SceneGraph",
    "Session",
    "SessionBusyError",
    "SessionFailedError",
    "SessionInfo",
    "SessionNotFoundError",
    "SnapshotGoneError",
    "SgnavConnectionError",
    "SgnavError",
    "SessionOwnedElsewhereError",
    "StorageUnavailableError",
    "StaleSequenceError",
    "ReasoningStep",
    "SubgraphExplanation",
    "Target",
    "Timings",
    "TooManySessionsError",
    "UnauthenticatedError",
    "UnsupportedOptionError",
    "__version__",
]
