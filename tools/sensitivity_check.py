"""Compare a skill's optimum sensitivities ``dq*/dx`` from its program's KKT conditions with
central differences of precise solves, on the same demos: how far apart, and how long each
takes.

Usage: python tools/sensitivity_check.py --skill MODULE:CLASS [--goals 12] [--seed 0]
       [--json out.json]
The test suite's skills need ``PYTHONPATH=tests``, e.g.
``--skill tests/test_kkt_sensitivity.py:PartFoldedFourLink``.

The demos are the optimal poses of ``--goals`` goals drawn uniformly in the skill's region
(seeded; goals the optimiser refuses are left out and counted). Per demo: the largest entry
of ``|kkt − differences|`` over the largest of ``|differences|``, and its active set. Prints
the largest and the median of that difference, each method's time per demo
(``demo_sensitivities(method="kkt")`` and ``(method="differences")``, one timed call each, the
first warmed on one demo), their ratio, the demos the KKT conditions leave to the differences
and the machine's load; ``--json`` writes them with the software versions
(docs/DESIGN.md §14). The skill needs ``optimum_sensitivity`` (every ``DrakeIKSkill`` has it).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from drake_manifold import DemoSet, DrakeManifoldError, load_skill
from drake_manifold.io import format_machine_load, machine_load, software_versions, write_json
from drake_manifold.learning import demo_sensitivities
from drake_manifold.skills import pose_active_sets
from drake_manifold.utils import (
    check_distinct_files,
    check_output_file,
    non_negative_int,
    run_tool,
    skill_file,
)


def _demos(skill, goals: np.ndarray) -> tuple[DemoSet, int]:
    """The optimal poses of ``goals`` as demos, and how many goals the optimiser refused."""
    poses = [skill.solve(goal) for goal in goals]
    kept = np.array([p.success for p in poses])
    q = np.array([p.q for p, ok in zip(poses, kept, strict=True) if ok])
    return DemoSet(q, goals[kept], np.zeros(len(q), dtype=int)), int((~kept).sum())


def _timed_per_demo(skill, demos: DemoSet, method: str) -> tuple[np.ndarray, float]:
    """``demo_sensitivities`` with ``method`` and its time per demo (s), after a warm-up."""
    demo_sensitivities(skill, demos.subset(np.arange(1)), method=method)
    start = time.perf_counter()
    out = demo_sensitivities(skill, demos, method=method)
    return out, (time.perf_counter() - start) / len(demos)


def measure(skill_spec: str, goals: int, seed: int) -> dict:
    """The comparison of the module docstring, as a JSON-ready dict."""
    skill = load_skill(skill_spec)
    if not callable(getattr(skill, "optimum_sensitivity", None)):
        raise SystemExit(f"{skill.name} has no optimum_sensitivity: nothing to compare")
    lower, upper = skill.region.lower, skill.region.upper
    drawn = lower + (upper - lower) * np.random.default_rng(seed).uniform(size=(goals, len(lower)))
    demos, refused = _demos(skill, drawn)
    if not len(demos):
        raise SystemExit(f"the optimiser refused all {goals} goals")
    undetermined = [
        i for i in range(len(demos)) if skill.optimum_sensitivity(demos.x[i], demos.q[i]) is None
    ]
    if undetermined:
        kept = np.setdiff1d(np.arange(len(demos)), undetermined)
        demos = demos.subset(kept)
    differences, differences_s = _timed_per_demo(skill, demos, "differences")
    kkt, kkt_s = _timed_per_demo(skill, demos, "kkt")
    relative = np.abs(kkt - differences).max(axis=(1, 2)) / np.abs(differences).max(axis=(1, 2))
    faces = pose_active_sets(skill, demos.q) if hasattr(skill, "constraint_margins") else None
    return {
        "skill": skill.name,
        "goals": goals,
        "seed": seed,
        "refused_goals": refused,
        "undetermined_demos": len(undetermined),
        "demos": len(demos),
        "relative_difference_max": float(relative.max()),
        "relative_difference_median": float(np.median(relative)),
        "per_demo": [
            {"goal": x.tolist(), "relative_difference": float(r), "active_set": list(face)}
            for x, r, face in zip(demos.x, relative, faces or [()] * len(demos), strict=True)
        ],
        "kkt_ms_per_demo": 1e3 * kkt_s,
        "differences_ms_per_demo": 1e3 * differences_s,
        "differences_over_kkt": differences_s / kkt_s,
        "machine": machine_load().to_dict(),
        "versions": software_versions(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--skill", required=True, help="MODULE:CLASS or path/file.py:CLASS")
    parser.add_argument("--goals", type=int, default=12)
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    if args.goals < 1:
        parser.error("--goals must be at least 1")
    if args.json:
        check_output_file(args.json, "--json")
        check_distinct_files({"--json": args.json}, {"--skill": skill_file(args.skill)})
    try:
        result = measure(args.skill, args.goals, args.seed)
    except DrakeManifoldError as exc:
        print(f"sensitivity_check: {exc}", file=sys.stderr)
        return 2
    faces = sorted({tuple(row["active_set"]) for row in result["per_demo"]})
    print(
        f"{result['skill']}: {result['demos']} demos (active sets {[list(f) for f in faces]}; "
        f"{result['refused_goals']} goals refused, {result['undetermined_demos']} left to the "
        "differences)"
    )
    print(
        f"KKT against differences: relative difference max {result['relative_difference_max']:.2e}"
        f", median {result['relative_difference_median']:.2e}"
    )
    print(
        f"time per demo: KKT {result['kkt_ms_per_demo']:.2f} ms, differences "
        f"{result['differences_ms_per_demo']:.2f} ms ({result['differences_over_kkt']:.1f}x)"
    )
    print(format_machine_load(result["machine"]))
    if args.json:
        print(f"wrote {write_json(args.json, result)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_tool(main))
