"""Regenerates the checked-in gRPC stubs in ``src/sgnav_client/_pb`` from ``proto/``.

grpcio-tools writes absolute imports (``from sgnav.v1 import navigator_pb2``) that only
work when ``sgnav`` is a top-level package. The stubs live inside ``sgnav_client``
instead, so :func:`generate` rewrites exactly that one import into a relative one and
changes nothing else. ``tests/test_stubs.py`` runs the same function into a temporary
directory and compares the result byte for byte with the checked-in files.

Usage (from the repository root)::

    python3 clients/python/tools/gen_proto.py
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

PROTO_FILE = "sgnav/v1/navigator.proto"
# Files grpcio-tools writes for PROTO_FILE, and the names they are kept under.
GENERATED = {
    "sgnav/v1/navigator_pb2.py": "navigator_pb2.py",
    "sgnav/v1/navigator_pb2.pyi": "navigator_pb2.pyi",
    "sgnav/v1/navigator_pb2_grpc.py": "navigator_pb2_grpc.py",
}
ABSOLUTE_IMPORT = "from sgnav.v1 import navigator_pb2 as"
RELATIVE_IMPORT = "from . import navigator_pb2 as"

REPO_ROOT = Path(__file__).resolve().parents[3]
PROTO_ROOT = REPO_ROOT / "proto"
STUB_DIR = REPO_ROOT / "clients" / "python" / "src" / "sgnav_client" / "_pb"


def generate(proto_root: Path, out_dir: Path) -> list[Path]:
    """Runs grpcio-tools' protoc on ``proto_root/PROTO_FILE`` and writes the three stub
    files into ``out_dir`` with the relative import; returns their paths."""
    from grpc_tools import protoc  # imported here: only this tool and its test need it

    with tempfile.TemporaryDirectory() as tmp:
        args = [
            "grpc_tools.protoc",
            f"-I{proto_root}",
            f"--python_out={tmp}",
            f"--pyi_out={tmp}",
            f"--grpc_python_out={tmp}",
            str(proto_root / PROTO_FILE),
        ]
        code = protoc.main(args)
        if code != 0:
            raise RuntimeError(f"protoc failed with exit code {code}")
        out_dir.mkdir(parents=True, exist_ok=True)
        written = []
        for generated, kept in GENERATED.items():
            text = (Path(tmp) / generated).read_text(encoding="utf-8")
            if generated.endswith("_grpc.py"):
                if text.count(ABSOLUTE_IMPORT) != 1:
                    raise RuntimeError(f"expected one '{ABSOLUTE_IMPORT}' in {generated}")
                text = text.replace(ABSOLUTE_IMPORT, RELATIVE_IMPORT)
            target = out_dir / kept
            target.write_text(text, encoding="utf-8")
            written.append(target)
        return written


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        files = generate(PROTO_ROOT, Path(tmp))
        for f in files:
            shutil.copyfile(f, STUB_DIR / f.name)
            print(f"wrote {STUB_DIR / f.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
