"""The command line: help for every command, the humanoid demos and the model viewer."""

import json

import pytest

from drake_manifold.bars import HUMANOID_BARS
from drake_manifold.cli import build_parser, main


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
