"""The examples and the README's quick start run against the real server."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from _support import REPO_ROOT, Server
from sgnav_client.types import ACTIONS

EXAMPLES = REPO_ROOT / "examples" / "python"


@pytest.mark.parametrize("transport", ["http", "grpc"])
def test_box_room_example_prints_decisions_until_stop(server: Server, transport: str) -> None:
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "box_room.py"), "--url", server.url, "--transport", transport],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    lines = [line for line in out.splitlines() if line.startswith("seq")]
    assert lines and lines[0].split()[:3] == ["seq", "1", "turn_left"]
    assert lines[-1].split()[2] == "stop"
    assert "stopped" in out and "from the bed" in out


def test_fleet_example_runs_ten_robots_on_one_client(server: Server) -> None:
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "fleet.py"), "--url", server.url, "--robots", "10", "--max-steps", "30"],
        capture_output=True, text=True, timeout=300, check=True,
    ).stdout  # fmt: skip
    robots = [line for line in out.splitlines() if line.startswith("robot ")]
    assert len(robots) == 10 and not any("failed" in line for line in robots)
    assert re.search(r"^10 robots, \d+ frames in", out, re.MULTILINE)


def test_readme_quick_start_runs_as_written(server: Server) -> None:
    readme = (REPO_ROOT / "README.md").read_text()
    block = re.search(r"<!-- python-quickstart -->\n```python\n(.*?)```\n<!-- /python-quickstart -->", readme, re.S)
    assert block, "the README's Python quick start is marked with <!-- python-quickstart -->"
    code = block.group(1)
    assert 'Client("http://127.0.0.1:8080")' in code
    # The only change: the test server's port instead of the default 8080.
    code = code.replace("http://127.0.0.1:8080", server.url)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    seq, action, *summary = out.stdout.split()
    assert seq == "1" and action in ACTIONS and summary
