"""CLI: bad arguments exit with code 2 and one line, no traceback."""

import pytest
from typer.testing import CliRunner

from mjhop.cli import app

runner = CliRunner()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["optimize", "--actuator", "xea", "--cost", "el", "--transmission", "knee"], "unknown actuator 'xea'"),
        (["optimize", "--actuator", "pea", "--cost", "work", "--transmission", "knee"], "unknown cost function"),
        (["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "gear"], "unknown transmission"),
        (["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "knee", "--fix-k", "-3"], "fix_k"),
        (["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "knee", "--fix-nr", "0.2"], "fix_nr"),
        (["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "knee", "--starts", "0"], "--starts"),
    ],
)
def test_bad_arguments(args, message, tmp_path):
    res = runner.invoke(app, [*args, "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert message in res.output
    assert "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_check_rejects_a_foreign_file(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text("{}")
    res = runner.invoke(app, ["check", str(bad)])
    assert res.exit_code == 2 and "not an mjhop solution" in res.output
