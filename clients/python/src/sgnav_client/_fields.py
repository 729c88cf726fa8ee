"""Lenient field readers shared by the typed values (``types``, ``_graph``): a missing
field becomes what protobuf would give (0, ``""``, or ``None`` for optional ones)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

Point2 = tuple[float, float]
Vec3 = tuple[float, float, float]
JsonObject = Mapping[str, Any]


def _extra(obj: JsonObject, known: frozenset[str]) -> dict[str, Any]:
    return {k: v for k, v in obj.items() if k not in known}


def _float(value: Any, default: float = 0.0) -> float:
    return default if value is None else float(value)


def _opt_float(value: Any) -> float | None:
    return None if value is None else float(value)


def _int(value: Any, default: int = 0) -> int:
    return default if value is None else int(value)


def _opt_int(value: Any) -> int | None:
    return None if value is None else int(value)


def _str(value: Any) -> str:
    return "" if value is None else str(value)


def _opt_str(value: Any) -> str | None:
    return None if value is None else str(value)


def _point2(value: Any) -> Point2:
    x, y = value
    return (float(x), float(y))


def _opt_point2(value: Any) -> Point2 | None:
    return None if value is None else _point2(value)


def _vec3(value: Any) -> Vec3:
    x, y, z = value
    return (float(x), float(y), float(z))
