"""The checked-in gRPC stubs are exactly what grpcio-tools generates from proto/ today."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from _support import REPO_ROOT

TOOLS = REPO_ROOT / "clients" / "python" / "tools" / "gen_proto.py"
STUBS = REPO_ROOT / "clients" / "python" / "src" / "sgnav_client" / "_pb"


def _generator():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("gen_proto", TOOLS)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["gen_proto"] = module
    spec.loader.exec_module(module)
    return module


def test_checked_in_stubs_match_a_fresh_generation(tmp_path: Path) -> None:
    pytest.importorskip("grpc_tools", reason="grpcio-tools is not installed")
    gen = _generator()
    written = gen.generate(REPO_ROOT / "proto", tmp_path)
    assert sorted(p.name for p in written) == sorted(gen.GENERATED.values())
    for fresh in written:
        kept = STUBS / fresh.name
        assert kept.exists(), f"{kept} is missing; run python3 clients/python/tools/gen_proto.py"
        assert kept.read_bytes() == fresh.read_bytes(), (
            f"{kept.name} differs from what grpcio-tools generates from proto/; "
            "run python3 clients/python/tools/gen_proto.py"
        )


def test_stubs_describe_the_navigator_service() -> None:
    from sgnav_client._pb import navigator_pb2 as pb

    service = pb.DESCRIPTOR.services_by_name["Navigator"]
    assert service.full_name == "sgnav.v1.Navigator"
    navigate = service.methods_by_name["Navigate"]
    assert navigate.client_streaming and navigate.server_streaming
