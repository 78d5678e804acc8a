"""What a newcomer meets on the command line: the seed chooses the walk, one rule for output
folders, footstep CSVs as documented, an honest ``bench --baselines``, a clean tree, a walk
told in two lines, and consistent options."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_manifold.cli.main import build_parser, main
from drake_manifold.errors import DataFileError
from drake_manifold.humanoid.planning.footstep_files import load_footsteps
from drake_manifold.humanoid.planning.footsteps import footsteps_from_targets

REPO = Path(__file__).resolve().parents[1]


def _summary(scenario) -> dict:
    """A walk summary as run_walk returns it (the keys the command reads), files included."""
    files = {}
    if scenario.html is not None:
        files["html"] = str(scenario.html)
    if scenario.json_path is not None:
        files["json"] = str(scenario.json_path)
    return {
        "steps_requested": scenario.steps,
        "steps_completed": scenario.steps,
        "fell": False,
        "fall_reason": None,
        "fall_time_s": None,
        "foothold_error_max_m": 0.00077,
        "real_time_factor": 2.4,
        "error": None,
        "seed": scenario.seed,
        "goal": None,
        "pushes": [],
        "replan_count": 0,
        "steps": [{"step": k} for k in range(scenario.steps)],
        "files": files,
    }


@pytest.fixture
def walks_seen(monkeypatch, tmp_path):
    """Every scenario the command runs, the simulation replaced by a stand-in summary."""
    from drake_manifold.humanoid.sim import walk

    seen = []

    def stand_in(scenario, **kwargs):
        seen.append(scenario)
        return _summary(scenario)

    monkeypatch.setattr(walk, "run_walk", stand_in)
    monkeypatch.chdir(tmp_path)
    return seen


# --- 1. the seed chooses the footsteps --------------------------------------------------------
def test_walk_seed_chooses_the_default_walk(walks_seen, capsys):
    from drake_manifold.humanoid import WalkScenario
    from drake_manifold.humanoid.sim import DEFAULT_MIN_STEP_M

    for seed in (0, 3, 4):
        assert main(["walk", "--seed", str(seed), "--no-progress"]) == 0
        assert f"walk (seed {seed})" in capsys.readouterr().out
    assert [s.seed for s in walks_seen] == [0, 3, 4]
    # Seed 0 is the default walk of before: 6 forward steps, walk.html and walk.json here.
    today = WalkScenario(
        steps=6, seed=0, min_step=DEFAULT_MIN_STEP_M, html="walk.html", json_path="walk.json"
    )
    assert walks_seen[0] == today
    assert walks_seen[1] == WalkScenario(**{**vars(today), "seed": 3})
    # --steps 6 with the default walk's step length is that walk.
    assert main(["walk", "--steps", "6", "--min-step", str(DEFAULT_MIN_STEP_M)]) == 0
    assert walks_seen[-1].seed == 0 and walks_seen[-1].footsteps_file is None


def test_seeds_3_and_4_walk_different_footsteps(walks_seen):
    from drake_manifold.humanoid import StepPlanner
    from drake_manifold.humanoid.sim.walk import walk_footsteps

    for seed in (3, 4):
        assert main(["walk", "--seed", str(seed), "--no-progress"]) == 0
    planner = StepPlanner.default()
    targets = [[f.target for f in walk_footsteps(s, planner)[1]] for s in walks_seen]
    assert len(targets[0]) == len(targets[1]) == 6
    assert not np.allclose(targets[0], targets[1])


def test_a_real_walk_records_its_seed_and_makes_its_folder(tmp_path, capsys):
    out = tmp_path / "out" / "walk.json"
    assert main(["walk", "--steps", "1", "--seed", "3", "--json", str(out), "--no-progress"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert json.loads(out.read_text())["seed"] == 3
    assert len(lines) == 2
    assert lines[0].startswith("walk (seed 3): 1 steps, no fall, footholds within ")
    assert lines[1] == f"wrote {out} (summary)"


# --- 6. a walk in two lines -------------------------------------------------------------------
def test_a_walk_says_what_happened_and_where_the_files_are(walks_seen, capsys):
    assert main(["walk", "--steps", "3", "--no-progress"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines == [
        "walk (seed 0): 3 steps, no fall, footholds within 0.77 mm, 2.4x real time",
        "no files written (use --json F / --html F)",
    ]
    assert main(["walk", "--no-progress"]) == 0
    assert capsys.readouterr().out.strip().splitlines()[1] == (
        "wrote walk.html (recording: open it in a browser), walk.json (summary)"
    )
    assert main(["walk", "--steps", "3", "--print-json", "--no-progress"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == _summary(walks_seen[-1])


def test_a_fall_is_told_and_exits_1(monkeypatch, walks_seen, capsys):
    from drake_manifold.humanoid.sim import walk

    def falls(scenario, **kwargs):
        return {**_summary(scenario), "fell": True, "fall_time_s": 1.5, "steps_completed": 1}

    monkeypatch.setattr(walk, "run_walk", falls)
    assert main(["walk", "--steps", "3", "--no-progress"]) == 1
    assert "1 of 3 steps, FELL at 1.50 s" in capsys.readouterr().out


# --- 2. output folders ------------------------------------------------------------------------
def test_every_output_file_gets_its_folder(walks_seen, tmp_path, capsys):
    page = tmp_path / "new" / "deeper" / "model.html"
    assert main(["view", "khr1hv", "--html", str(page)]) == 0
    assert page.is_file()
    assert main(["walk", "--html", "out/walk.html", "--json", "out/walk.json"]) == 0
    assert walks_seen[-1].html == Path("out/walk.html")


# --- 3. footstep CSVs -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "text",
    [
        "0.02,-0.04\n0.04,0.04\n",  # no header: x,y per row
        "x,y\n0.02,-0.04\n0.04,0.04\n",
        "\ufeffx,y\n0.02,-0.04\n0.04,0.04\n",  # a spreadsheet's UTF-8 BOM
        "0.02,-0.04,left\n0.04,0.04,right\n",  # x,y,stance
        "y,x\n-0.04,0.02\n0.04,0.04\n",
    ],
)
def test_footstep_csvs_with_or_without_a_header(text, tmp_path):
    path = tmp_path / "plan.csv"
    path.write_bytes(text.encode())
    steps, _ = load_footsteps(path)
    assert steps == footsteps_from_targets([(0.02, -0.04), (0.04, 0.04)])


def test_csv_rows_are_numbered_by_their_line_and_extra_columns_refused(tmp_path):
    path = tmp_path / "plan.csv"
    path.write_text("x,y\n\n0.02,-0.04\n\n0.04,0.04\n")
    assert load_footsteps(path)[1] == ["row 3 of plan.csv", "row 5 of plan.csv"]
    path.write_text("0.02,-0.04\n\n0.04,0.04\n")
    assert load_footsteps(path)[1] == ["row 1 of plan.csv", "row 3 of plan.csv"]
    path.write_text("x,y\n0.02,-0.04\n\n0.04,0.04,left,9\n")
    with pytest.raises(DataFileError, match="row 4: expected x,y"):
        load_footsteps(path)
    path.write_text("x,y,z\n0.02,-0.04,0\n")
    with pytest.raises(DataFileError, match="row 1: the CSV header needs columns x and y"):
        load_footsteps(path)
    path.write_text("0.02,-0.04\n0.04,abc\n")
    with pytest.raises(DataFileError, match="row 2: x and y must be numbers"):
        load_footsteps(path)


# --- 5. a clean tree --------------------------------------------------------------------------
def test_push_figure_writes_under_out_by_default():
    sys.path.insert(0, str(REPO / "tools"))
    try:
        import push_figure
    finally:
        sys.path.remove(str(REPO / "tools"))
    assert push_figure.build_parser().parse_args([]).out == Path("out/fig5_walk_push.png")
    given = push_figure.build_parser().parse_args(["--out", "docs/fig5_walk_push.png"])
    assert given.out == Path("docs/fig5_walk_push.png")


DEFAULT_OUTPUTS = [
    "walk.html",
    "walk.json",
    "report.json",
    "report.npz",
    "arm_manifold.npz",
    "keep_out.npz",
    "walk_bars.json",
    "quick.json",
    "before.json",
    "notebooks/out/fig5_your_own_skill.png",
    "out/fig5_walk_push.png",
]


@pytest.mark.skipif(not (REPO / ".git").exists(), reason="not a git checkout")
@pytest.mark.parametrize("name", DEFAULT_OUTPUTS)
def test_default_outputs_do_not_dirty_the_tree(name):
    done = subprocess.run(["git", "check-ignore", "-q", name], cwd=REPO, check=False)
    assert done.returncode == 0, f"{name} is not ignored by git"


# --- 7. consistent options --------------------------------------------------------------------
def _parsers():
    from test_cli import _subparsers

    return list(_subparsers(build_parser()))


def test_no_abbreviated_or_unknown_option_is_taken(capsys):
    for argv in (["walk", "--step", "3"], ["walk", "--stpes", "3"]):
        with pytest.raises(SystemExit) as done:
            build_parser().parse_args(argv)
        assert done.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("usage: drake-manifold walk ")
        assert f"unrecognized arguments: {' '.join(argv[1:])}" in err
    for name, parser in _parsers():
        assert parser.allow_abbrev is False, name


def test_defaults_are_shown_and_seeds_are_0_unless_the_help_says_why():
    help_text = {name: " ".join(p.format_help().split()) for name, p in _parsers()}
    assert "number of random steps (default 6)" in help_text["walk"]
    assert "random steps per walk (default 20)" in help_text["walks"]
    for name, parser in _parsers():
        for action in parser._actions:
            if action.dest == "seed" and action.default not in (None, 0):
                assert "the protocol's evaluation seed" in action.help, name
            if action.dest == "trials":
                assert "each" in action.help, f"{name} --trials does not say what a trial is"


# --- 4. an honest bench --baselines -----------------------------------------------------------
def _bar(passed: bool) -> dict:
    return {"value": 1.0 if passed else 3.0, "bound": 2.0, "kind": "<=", "passed": passed}


@pytest.fixture
def stand_in_tables(monkeypatch):
    """The baselines' heavy runners replaced: each humanoid table has a planner bar and a
    candidate planner's bar whose verdicts the test sets."""
    from drake_manifold.bench import baselines

    verdicts = {"planner": True, "candidate": True}

    def humanoid_tables(seed, quick, progress=False):
        table = {
            "methods": {},
            "bars": {"interp_rmse": _bar(verdicts["planner"])},
            "candidate_bars": {"a candidate": {"interp_rmse": _bar(verdicts["candidate"])}},
        }
        return {"KHR-1HV swing": table}

    monkeypatch.setattr(baselines, "_humanoid_tables", humanoid_tables)
    return verdicts


@pytest.mark.parametrize(
    "planner, candidate, status", [(True, True, 0), (False, True, 1), (True, False, 0)]
)
def test_bench_baselines_exits_1_on_any_fail_line(
    planner, candidate, status, stand_in_tables, capsys
):
    """The default planner's bars decide the exit status and are the only FAIL lines; a
    candidate's missed bar is reported beside as short."""
    stand_in_tables.update(planner=planner, candidate=candidate)
    assert main(["bench", "--baselines", "humanoid", "--quick", "--no-progress"]) == status
    out = capsys.readouterr().out
    assert ("FAIL" in out) == (status == 1)
    assert ("short (a candidate's" in out) == (not candidate)


def test_bench_baselines_shows_progress_unless_told_not_to(stand_in_tables, monkeypatch, capsys):
    monkeypatch.delenv("DRAKE_MANIFOLD_NO_PROGRESS", raising=False)
    assert main(["bench", "--baselines", "humanoid", "--seed", "0"]) == 0
    assert "bench --baselines" in capsys.readouterr().err
    assert main(["bench", "--baselines", "humanoid", "--seed", "0", "--no-progress"]) == 0
    assert "bench --baselines" not in capsys.readouterr().err


def test_the_quick_humanoid_tables_run_on_a_seed_with_ground_truth(monkeypatch):
    """Quick: one KHR-1HV step per kind on seed 5 (seed 0's first extrapolated step has no
    ground truth, which made the quick run fail); a given --seed is used as given."""
    from drake_manifold.bench import baselines

    asked = []

    def compare_humanoid(trials, seed, show_progress):
        asked.append((trials, seed))
        return {"skipped_steps": [], "phases": {}}

    import drake_manifold.humanoid.experiment.baselines as humanoid_baselines

    monkeypatch.setattr(humanoid_baselines, "compare_humanoid", compare_humanoid)
    baselines.run_baseline_benchmarks(["humanoid"], quick=True, progress=False)
    baselines.run_baseline_benchmarks(["humanoid"], quick=True, seeds=(2,), progress=False)
    assert asked == [(1, 5), (1, 2)]


@pytest.mark.slow
def test_bench_baselines_quick_humanoid_runs_for_real(capsys):
    status = main(["bench", "--baselines", "humanoid", "--quick", "--no-progress"])
    out = capsys.readouterr().out
    assert "KHR-1HV swing seed 5" in out
    assert status == (1 if "FAIL" in out else 0)
