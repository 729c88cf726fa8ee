"""The scene graph and map values (``GET .../graph``, ``GET .../map.png``); re-exported by
:mod:`sgnav_client.types`, where they are documented with the other values."""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field
from typing import Any

import numpy as np
import numpy.typing as npt

from ._fields import JsonObject, Point2, Vec3, _extra, _float, _int, _opt_int, _str, _vec3


@dataclass(frozen=True)
class GraphNode:
    """A scene-graph node: ``kind`` ``object``, ``group`` or ``room``; world metres."""

    id: str
    kind: str
    label: str
    confidence: float
    position: Vec3
    bbox_min: Vec3
    bbox_max: Vec3
    observations: int | None = None
    label_histogram: tuple[tuple[str, int], ...] = ()
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset(
        {"id", "kind", "label", "confidence", "position", "bbox", "observations", "label_histogram"}
    )

    @classmethod
    def from_json(cls, obj: JsonObject) -> GraphNode:
        bbox = obj.get("bbox") or {}
        return cls(
            id=_str(obj.get("id")),
            kind=_str(obj.get("kind")),
            label=_str(obj.get("label")),
            confidence=_float(obj.get("confidence")),
            position=_vec3(obj.get("position") or (0.0, 0.0, 0.0)),
            bbox_min=_vec3(bbox.get("min") or (0.0, 0.0, 0.0)),
            bbox_max=_vec3(bbox.get("max") or (0.0, 0.0, 0.0)),
            observations=_opt_int(obj.get("observations")),
            label_histogram=tuple(
                (_str(h.get("label")), _int(h.get("count")))
                for h in obj.get("label_histogram") or ()
            ),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class GraphEdge:
    """A scene-graph edge between two node ids."""

    source: str
    target: str
    kind: str
    relation: str
    range: str
    provenance: str
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset({"source", "target", "kind", "relation", "range", "provenance"})

    @classmethod
    def from_json(cls, obj: JsonObject) -> GraphEdge:
        return cls(
            source=_str(obj.get("source")),
            target=_str(obj.get("target")),
            kind=_str(obj.get("kind")),
            relation=_str(obj.get("relation")),
            range=_str(obj.get("range")),
            provenance=_str(obj.get("provenance")),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True)
class SceneGraph:
    """A session's scene graph at ``version``."""

    session_id: str
    version: int
    nodes: tuple[GraphNode, ...]
    edges: tuple[GraphEdge, ...]
    extra: dict[str, Any] = dc_field(default_factory=dict)

    _KNOWN = frozenset({"session_id", "version", "nodes", "edges"})

    @classmethod
    def from_json(cls, obj: JsonObject) -> SceneGraph:
        return cls(
            session_id=_str(obj.get("session_id")),
            version=_int(obj.get("version")),
            nodes=tuple(GraphNode.from_json(n) for n in obj.get("nodes") or ()),
            edges=tuple(GraphEdge.from_json(e) for e in obj.get("edges") or ()),
            extra=_extra(obj, cls._KNOWN),
        )


@dataclass(frozen=True, eq=False)
class MapImage:
    """The top-down occupancy map decoded from ``map.png``.

    ``image`` is ``(rows, cols, channels)`` uint8 as stored in the PNG: row 0 is the top
    (north, +y) edge. ``origin_x_m``/``origin_y_m`` are the world position of the
    image's lower-left corner and ``cell_m`` the cell size, from the
    ``x-sgnav-origin-x-m``, ``x-sgnav-origin-y-m`` and ``x-sgnav-cell-m`` headers (or
    the gRPC ``MapImage`` fields). Colours: grey unknown, white free, black obstacle,
    green frontier, blue trajectory, red agent, orange goal candidates.
    """

    image: npt.NDArray[np.uint8]
    origin_x_m: float
    origin_y_m: float
    cell_m: float

    def world_to_pixel(self, x_m: float, y_m: float) -> tuple[int, int]:
        """``(row, col)`` of the cell containing world point ``(x_m, y_m)``; may lie
        outside the image."""
        col = math.floor((x_m - self.origin_x_m) / self.cell_m)
        row_from_bottom = math.floor((y_m - self.origin_y_m) / self.cell_m)
        return (self.image.shape[0] - 1 - row_from_bottom, col)

    def pixel_to_world(self, row: int, col: int) -> Point2:
        """World ``(x, y)`` metres of the centre of pixel ``(row, col)``."""
        x = self.origin_x_m + (col + 0.5) * self.cell_m
        y = self.origin_y_m + (self.image.shape[0] - 1 - row + 0.5) * self.cell_m
        return (x, y)
