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
def test_output_into_a_missing_folder_is_a_clear_error(command, tmp_path, capsys):
    target = tmp_path / "missing" / "out.file"
    with pytest.raises(SystemExit) as done:
        main([*command, str(target)])
    assert done.value.code == 2
    assert "does not exist" in capsys.readouterr().err
    assert not target.parent.exists()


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
