"""The command line: help for every command, the humanoid demos and the model viewer."""

import json

import pytest

from drake_manifold.cli.main import build_parser, main
from drake_manifold.evaluation.bars import HUMANOID_BARS


@pytest.mark.parametrize(
    "command",
    [[], ["arm"], ["arm", "evaluate"], ["humanoid", "demos"], ["walk"], ["view"], ["bench"]],
)
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args([*command, "--help"])
    assert done.value.code == 0
    assert "usage: drake-manifold" in capsys.readouterr().out


def test_humanoid_demos_cli(tmp_path, capsys):
    out = tmp_path / "demos"
    code = main(
        [
            "humanoid",
            "demos",
            "--steps",
            "1",
            "--via",
            "4",
            "--out",
            str(out),
            "--seed",
            "3",
            "--no-progress",
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["all_phases"]["success_rate"] == 1.0
    assert (out / "swing.npz").is_file() and (out / "weight_shift.npz").is_file()


def test_view_writes_static_html(tmp_path):
    page = tmp_path / "khr1hv.html"
    assert main(["view", "khr1hv", "--html", str(page)]) == 0
    text = page.read_text()
    assert "<html" in text.lower() and len(text) > 10_000


def test_unknown_model_is_a_clear_error(capsys):
    assert main(["view", "robby", "--html", "x.html"]) == 1
    assert "unknown model 'robby'" in capsys.readouterr().err


def test_humanoid_evaluate_cli(tmp_path, capsys):
    report = tmp_path / "h.json"
    code = main(["humanoid", "evaluate", "--trials", "2", "--json", str(report), "--no-progress"])
    assert code == 0
    data = json.loads(report.read_text())
    for key in ("swing_rmse_deg_mean", "weight_shift_rmse_deg_mean"):
        assert data[key] < HUMANOID_BARS[key]
    assert report.with_suffix(".npz").is_file()
    assert "speedup_median" in capsys.readouterr().out


def test_version_names_the_package_and_drake(capsys):
    from importlib.metadata import version

    import drake_manifold

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert f"drake-manifold {drake_manifold.__version__}" in out
    assert f"drake {version('drake')}" in out


def _subparsers(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                for inner, subsub in _subparsers(sub):
                    yield f"{name} {inner}", subsub


def test_every_option_has_help_and_shows_its_default():
    for name, parser in _subparsers(build_parser()):
        help_text = parser.format_help()
        for action in parser._actions:
            if not action.option_strings or action.dest == "help":
                continue
            assert action.help, f"{name} {action.option_strings[0]} has no help text"
            if action.default is not None and action.default is not False:
                assert "default" in help_text, f"{name}: no default shown"
                assert str(action.default) in " ".join(help_text.split()), (
                    f"{name} {action.option_strings[0]}: default {action.default} not shown"
                )


def test_view_html_says_wrote_once(tmp_path, capsys):
    page = tmp_path / "arm.html"
    assert main(["view", "three_link_arm", "--html", str(page)]) == 0
    captured = capsys.readouterr()
    assert sum(line.startswith("wrote ") for line in captured.out.splitlines()) == 1
    assert page.is_file()
    assert "Meshcat listening" not in captured.out + captured.err


@pytest.mark.parametrize(
    "command",
    [
        ["view", "--html"],
        ["walk", "--html"],
        ["walk", "--json"],
        ["bench", "--json"],
        ["humanoid", "evaluate", "--json"],
        ["arm", "evaluate", "--json"],
    ],
)
def test_an_output_in_a_missing_folder_is_accepted_and_nothing_made_yet(command, tmp_path):
    """One rule for every command: a missing parent folder is created when the file is
    written, never while the options are read."""
    target = tmp_path / "missing" / "out.file"
    args = build_parser().parse_args([*command, str(target)])
    assert str(target) in {str(v) for v in vars(args).values()}
    assert not target.parent.exists()


@pytest.mark.parametrize(
    "command, option",
    [
        (["view", "khr1hv", "--html"], "--html"),
        (["walk", "--html"], "--html"),
        (["walk", "--json"], "--json"),
        (["bench", "--json"], "--json"),
        (["humanoid", "evaluate", "--no-progress", "--json"], "--json"),
        (["arm", "evaluate", "--no-progress", "--json"], "--json"),
    ],
)
def test_an_output_under_a_file_is_refused_naming_the_option(command, option, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main([*command, str(blocker / "sub" / "out.file")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err and "is a file" in err


def test_the_planner_mode_choices_are_the_planners_own():
    """The CLI reads the modes from the step planner: they are the step planner's."""
    from drake_manifold.humanoid.planning.step_planner import PHASE_MODELS, SWING_MODES

    choices = {
        action.dest: tuple(action.choices)
        for _, parser in _subparsers(build_parser())
        for action in parser._actions
        if action.dest in ("phase_model", "swing_mode")
    }
    assert choices == {"phase_model": PHASE_MODELS, "swing_mode": SWING_MODES}
