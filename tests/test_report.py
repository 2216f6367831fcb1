"""The report is rebuilt from saved results alone, with figures, a video, a recording and the verdict."""

from __future__ import annotations

import shutil

from typer.testing import CliRunner

from mjhop.cli import app
from tests.conftest import OPTIMA

NAMES = ("frictionless-pea-el", "frictionless-sea-el", "ballscrew-pea-el", "knee-sea-mech")


def test_report_rebuilds_from_saved_results(tmp_path):
    for name in NAMES:
        for suffix in (".npz", ".json"):
            shutil.copyfile(OPTIMA / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    res = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "report.md").read_text()
    assert "Where we agree with the paper" in text and "Which actuator wins" in text
    assert "knee-sea-mech" in text and "not converged" in text  # the unconverged optimum is named as such
    assert "**MuJoCo**: not run" in text and "| not run |" in text  # no validation.json, no checks.json here
    for link in [line.split("](")[1].split(")")[0] for line in text.splitlines() if "](" in line]:
        assert (tmp_path / link).exists(), link
    assert (tmp_path / "media" / "frictionless-sea-el.mp4").stat().st_size > 0
    assert (tmp_path / "media" / "frictionless-sea-el.rrd").stat().st_size > 0
    first = {p.name: p.read_bytes() for p in (tmp_path / "figures").glob("fig*.png")}
    assert CliRunner().invoke(app, ["report", str(tmp_path), "--no-media"]).exit_code == 0
    assert first == {p.name: p.read_bytes() for p in (tmp_path / "figures").glob("fig*.png")}


def test_report_of_an_empty_folder_is_a_clear_error(tmp_path):
    res = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert res.exit_code == 2 and "no solutions" in res.output
