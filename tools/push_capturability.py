"""What the push bars ask of a stepping planner: the capture analysis of the push table.

Usage: python tools/push_capturability.py [--table out/walk_push.json] [--seed 0]
       [--factors 1 1.5 2] [--delays 0.1 0.2] [--json out/push_capturability.json]

For each cell of the push table (``drake-manifold bench walk-push --json``; without
``--table`` the table is measured here for ``--seed`` alone, about 4 minutes), a push of
each factor times the per-step planner's survived impulse is simulated. The capture point
just after the push is classified (``drake_manifold.humanoid.capturability``): no step
needed, a capture step in the learnt range, one within the swing skill's reach, none within
one step; past the stance sole's outer edge, a side step of the stance foot, or outward
where not even that lands within the reach. Prints the table and the counts; writes the
JSON with the settings and software versions.
"""

import argparse
import json
from pathlib import Path

from drake_manifold.checks import check_output_file
from drake_manifold.errors import DrakeManifoldError
from drake_manifold.humanoid.capturability import format_capturability, push_capturability


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", type=Path, default=None, help="a bench walk-push JSON")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--factors", type=float, nargs="+", default=[1.0, 1.5, 2.0])
    parser.add_argument("--delays", type=float, nargs="+", default=[0.1, 0.2])
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    table = None
    if args.table is not None:
        try:
            table = json.loads(args.table.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SystemExit(f"error: {args.table} is not a walk-push table: {exc}") from None
    try:
        if args.json is not None:
            check_output_file(args.json)
        result = push_capturability(
            table, factors=args.factors, delays=args.delays, seed=args.seed, json_path=args.json
        )
    except DrakeManifoldError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(format_capturability(result))


if __name__ == "__main__":
    main()
