"""`steerstack bench WHAT ...`: the benchmarks, each printing figures (never pass/fail timing)."""

from __future__ import annotations

import importlib
import sys

BENCHES = {
    "planner": "benchmarks.planner_bench",  # the seven-stage cycle: paper, parking and dense cases, a reference
    "pipeline": "benchmarks.pipeline_bench",  # cross-process latencies, recorder completeness
    "threat": "benchmarks.threat_bench",  # tile + assessment per cycle (200 x 200 tile), over the planner's cycle
    "global": "benchmarks.global_bench",  # global planner strategies on their required cases (bay, dead end, ...)
    "fleet": "benchmarks.fleet_bench",  # one process per service serving N vehicles: missed cycles, cycle p99, CPU
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] not in BENCHES:
        print(f"usage: steerstack bench {{{','.join(BENCHES)}}} [options]  (--help after the name)", file=sys.stderr)
        return 2
    return importlib.import_module(BENCHES[argv[0]]).main(argv[1:])


if __name__ == "__main__":
    sys.exit(main())
