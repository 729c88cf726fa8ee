"""The size of a schemathesis run of scripts/test_api_fuzz.sh, from its NDJSON event log:
per phase, how many operations it exercised and how many test cases (examples) it sent,
the stateful scenarios, and how many frames the server actually decided (a 200 from
POST /v1/sessions/{id}/frames: the runs got past validation into frame processing).
Usage: api_fuzz_summary.py EVENTS.ndjson SEED ELAPSED_S MAX_EXAMPLES. Exits 1 when the log
holds no test case, or no frame was decided: a run that tested nothing must not pass.
"""

import json
import sys
from collections import defaultdict

PHASES = ("examples", "coverage", "fuzzing", "stateful")


def spec_operations() -> set[str]:
    """`METHOD /path` of every operation in openapi.yaml."""
    import yaml  # schemathesis depends on PyYAML

    with open("openapi.yaml", encoding="utf-8") as f:
        spec = yaml.safe_load(f)
    methods = {"get", "put", "post", "delete", "patch", "head", "options", "trace"}
    return {
        f"{method.upper()} {path}"
        for path, item in spec["paths"].items()
        for method in item
        if method in methods
    }


def main() -> int:
    path, seed, elapsed, max_examples = sys.argv[1:5]
    cases: dict[str, int] = defaultdict(int)
    operations: dict[str, set[str]] = defaultdict(set)
    scenarios: dict[str, int] = defaultdict(int)
    frames_decided: dict[str, int] = defaultdict(int)
    with open(path, encoding="utf-8") as f:
        for line in f:
            event = json.loads(line)
            finished = event.get("ScenarioFinished")
            if finished is None:
                continue
            phase = finished["phase"]
            recorder = finished["recorder"]
            if recorder.get("cases"):
                scenarios[phase] += 1
            for node in recorder.get("cases", {}).values():
                case = node["value"]
                cases[phase] += 1
                # The spec's operations only: the coverage phase also sends methods the
                # spec does not declare, to check they are refused.
                operations[phase].add(f"{case['method'].upper()} {case['path']}")
            for interaction in recorder.get("interactions", {}).values():
                request, response = interaction["request"], interaction.get("response")
                if (
                    response is not None
                    and request["method"] == "POST"
                    and request["uri"].rstrip("/").endswith("/frames")
                    and response["status_code"] == 200
                ):
                    frames_decided[phase] += 1
    declared = spec_operations()
    for phase in operations:
        operations[phase] &= declared
    all_ops = set().union(*operations.values()) if operations else set()
    total = sum(cases.values())
    print(
        f"api fuzz: seed {seed}, {len(all_ops)} operations x at most {max_examples} examples"
        f" per phase: {total} test cases in {elapsed} s"
    )
    for phase in PHASES:
        extra = f", {scenarios[phase]} scenarios" if phase == "stateful" else ""
        print(
            f"api fuzz:   {phase:<9} {len(operations[phase]):>2} operations,"
            f" {cases[phase]:>5} test cases{extra}, {frames_decided[phase]} frames decided"
        )
    if total == 0:
        print("api fuzz: no test case ran", file=sys.stderr)
        return 1
    if sum(frames_decided.values()) == 0:
        print("api fuzz: no frame reached frame processing", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
