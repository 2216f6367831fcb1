"""CLI: bad arguments exit with code 2 and one line, no traceback."""

import pytest
from typer.testing import CliRunner

from mjhop.cli import app

runner = CliRunner()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["optimize", "--actuator", "xea", "--cost", "el", "--transmission", "knee"],
            "'xea' is not one of 'pea', 'sea'",
        ),
        (
            ["optimize", "--actuator", "pea", "--cost", "work", "--transmission", "knee"],
            "'work' is not one of 'mech', 'therm', 'el'",
        ),
        (
            ["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "gear"],
            "'gear' is not one of 'frictionless', 'ballscrew'",
        ),
        (["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "knee", "--fix-k", "-3"], "fix_k"),
        (["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "knee", "--fix-nr", "0.2"], "fix_nr"),
        (["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "knee", "--starts", "0"], "--starts"),
        (
            ["optimize", "--actuator", "pea", "--cost", "el", "--transmission", "knee", "--linear-solver", "lu"],
            "use one of mumps",
        ),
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


def test_model_from_a_design(tmp_path):
    out = tmp_path / "m.xml"
    res = runner.invoke(app, ["model", "--actuator", "sea", "--k", "50", "--n-r", "300", "--out", str(out)])
    assert res.exit_code == 0, res.output
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.tendon_stiffness[0] == 50.0 and m.nq == 3


def test_model_from_a_solution(coarse_solution, tmp_path):
    path = coarse_solution.save(tmp_path)
    out = tmp_path / "opt.xml"
    res = runner.invoke(app, ["model", str(path), "--out", str(out)])
    assert res.exit_code == 0, res.output
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(out))
    # MuJoCo's to_xml() writes 6 significant digits (documented in mjhop.sim.mjcf)
    assert m.tendon_stiffness[0] == pytest.approx(coarse_solution.k, rel=1e-5)
    assert m.actuator_gear[0, 0] == pytest.approx(coarse_solution.n, rel=1e-5)


@pytest.mark.parametrize("args", [["--actuator", "pea", "--k", "-5", "--n-r", "3"], ["--actuator", "pea"]])
def test_model_bad_input(args, tmp_path):
    res = runner.invoke(app, ["model", *args, "--out", str(tmp_path / "m.xml")])
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1


@pytest.mark.parametrize("args", [["--jobs", "0"], ["--starts", "0"], ["--linear-solver", "lu"]])
def test_reproduce_bad_arguments(args, tmp_path):
    res = runner.invoke(app, ["reproduce", "--out", str(tmp_path), *args])
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1


OPTIMUM = "models/optima/frictionless-pea-el.json"


def test_validate_json_reports_the_replay():
    import json

    res = runner.invoke(app, ["validate", OPTIMUM, "--json", "--hops", "2"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    for key in (
        "apex_height",
        "apex_error",
        "period",
        "cost_sim",
        "cost_opt",
        "cost_rel_error",
        "energy_residual",
        "touchdown_foot_velocity",
        "warnings",
    ):
        assert key in out
    assert abs(out["apex_error"]) < 5e-3 and len(out["hops"]) == 2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["validate", OPTIMUM, "--actuation", "magic"], "form 'magic'"),
        (["validate", OPTIMUM, "--hops", "0"], "at least 1 hop"),
        (["validate", OPTIMUM, "--timestep", "0.5"], "timestep"),
        (["validate", "nowhere.json"], "no such solution file"),
    ],
)
def test_validate_bad_arguments(args, message):
    res = runner.invoke(app, args)
    assert res.exit_code == 2
    assert message in res.output and "Traceback" not in res.output


def test_robustness_json_reports_the_study(tmp_path):
    import json

    res = runner.invoke(
        app,
        [
            "robustness",
            "models/optima/frictionless-sea-el.json",
            "--param",
            "k=-0.1:0.1:2",
            "--hops",
            "2",
            "--json",
            "--out",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output.strip().splitlines()[-1])
    for key in ("survival", "apex_error_p95", "cost_increase_median", "steps_per_s"):
        assert key in out
    assert out["runs"] == 2 and out["survival"] == 1.0
    assert (tmp_path / "summary.json").exists() and list(tmp_path.glob("chunk-*.npz"))


def test_robustness_text_says_the_share_on_target_by_both_bands():
    """The text summary gives the share of runs on target from hop 3 on within both bands, the fall height's
    (the robustness study's check) and the apex height's, as `robustness.summary` counts them."""
    import json

    args = ["robustness", "models/optima/frictionless-sea-el.json", "--param", "k=-0.1:0.1:2", "--hops", "4"]
    text = runner.invoke(app, args)
    data = json.loads(runner.invoke(app, [*args, "--json"]).output.strip().splitlines()[-1])
    assert text.exit_code == 0, text.output
    expected = (
        f"on target from hop 3 {data['on_target_fall_steady']:.1%} (within 5% of the fall height) / "
        f"{data['on_target_steady']:.1%} (of the apex height)"
    )
    assert expected in text.output


def test_robustness_bad_arguments():
    res = runner.invoke(app, ["robustness", OPTIMUM, "--param", "q=0:1:2"])
    assert res.exit_code == 2 and "NAME=FROM:TO:COUNT" in res.output
    res = runner.invoke(app, ["robustness", OPTIMUM, "--executor", "dask"])
    assert res.exit_code == 2 and "--address" in res.output
    res = runner.invoke(app, ["robustness", OPTIMUM, "--weight-scale", "1"])
    assert res.exit_code == 2 and "--mode lqr" in res.output
    res = runner.invoke(app, ["robustness", OPTIMUM, "--mode", "lqr", "--weight-scale", "-1"])
    assert res.exit_code == 2 and "positive" in res.output and "Traceback" not in res.output


def test_robustness_requires_the_studys_on_target_count():
    """--require-on-target-fall is the robustness study's check (every apex of hops 3 on within 5 % of the fall
    height): a share the runs reach passes (exit 0), one above it fails (exit 1, naming the count); a share
    outside [0, 1] is refused (exit 2)."""
    import json

    args = ["robustness", "models/optima/frictionless-sea-el.json", "--mode", "lqr", "--hops", "4", "--json"]
    res = runner.invoke(app, [*args, "--require-on-target-fall", "1"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output.strip().splitlines()[-1])["on_target_fall_steady"] == 1.0
    res = runner.invoke(app, [*args, "--require-on-target-fall", "1", "--param", "k=-0.5:-0.5:1"])
    out = json.loads(res.output.strip().splitlines()[-1])
    assert res.exit_code == 1 and out["on_target_fall_steady"] < 1 and "on_target_fall_steady" in out["misses"][0]
    res = runner.invoke(app, [*args, "--require-on-target-fall", "1.5"])
    assert res.exit_code == 2 and "--require-on-target-fall 1.5" in res.output


def test_robustness_runs_the_lqr_at_the_weight_scale_given():
    """--weight-scale reaches the LQR: the nominal hop under a stiffer LQR costs another amount."""
    import json

    def cost(*extra):
        args = ["robustness", "models/optima/frictionless-sea-el.json", "--mode", "lqr", "--hops", "3", "--json"]
        res = runner.invoke(app, [*args, *extra])
        assert res.exit_code == 0, res.output
        return json.loads(res.output.strip().splitlines()[-1])["cost_increase_median"]

    assert cost() == cost("--weight-scale", "0.1")  # the LQR's default weight
    assert abs(cost("--weight-scale", "10") - cost()) > 1e-3


def test_robustness_resolves_the_step_as_the_study_does():
    """--resolve-step runs at the step `robustness.at_monte_carlo_step` gives: frictionless-sea-therm's nominal
    LQR hop costs over 2 % more at 1e-3 than at its resolving step (docs/robustness), so it runs finer;
    frictionless-sea-el's does not, so it stays at 1e-3. With --timestep, or another controller than the LQR
    (whose nominal hop drifts, so no step settles it), it is refused."""
    import json

    def step(name, *extra):
        args = ["robustness", f"models/optima/{name}.json", "--mode", "lqr", "--hops", "3", "--json", *extra]
        res = runner.invoke(app, args)
        assert res.exit_code == 0, res.output
        return json.loads(res.output.strip().splitlines()[-1])["timestep"]

    assert step("frictionless-sea-therm") == 1e-3
    assert step("frictionless-sea-therm", "--resolve-step") == 2.5e-4
    assert step("frictionless-sea-el", "--resolve-step") == 1e-3
    res = runner.invoke(app, ["robustness", OPTIMUM, "--mode", "lqr", "--resolve-step", "--timestep", "5e-4"])
    assert res.exit_code == 2 and "leave --timestep out" in res.output
    res = runner.invoke(app, ["robustness", OPTIMUM, "--mode", "open-loop", "--resolve-step"])
    assert res.exit_code == 2 and "add --mode lqr" in res.output


def test_sweep_bad_arguments():
    """Each refused with exit 2 and a message naming the fix, before anything is solved."""
    cases = [
        (["--executor", "ray"], "use local, or dask"),
        (["--executor", "dask"], "--address"),
        (["--bisections", "-1"], "use 0 or more"),
        (["--cost", "energy"], "unknown cost functions"),
        (["--from", "10", "--to", "1"], "0 < from < to"),
        (["--linear-solver", "lu"], "use one of mumps"),
    ]
    for extra, message in cases:
        res = runner.invoke(app, ["sweep", "n_l", *extra])
        assert res.exit_code == 2 and message in res.output, (extra, res.output)
    res = runner.invoke(app, ["sweep", "height"])
    assert res.exit_code == 2 and "sweep quantity" in res.output


def test_reproduce_passes_its_search_switches(monkeypatch, tmp_path):
    """--release-siblings, --chain and --no-refine reach the study; by default siblings and the chain are off,
    the accuracy refinement on."""
    from mjhop.studies import reproduce as rep

    seen = {}

    class StopError(Exception):
        pass

    def fake_run(out, *, options, chain, **_):
        seen.update(siblings=options.release_siblings, chain=chain, refine=options.refine_grid is not None)
        raise StopError

    monkeypatch.setattr(rep, "run", fake_run)
    args = ["reproduce", "--out", str(tmp_path), "--release-siblings", "--chain", "--no-refine", "--jobs", "1"]
    res = runner.invoke(app, args)
    assert isinstance(res.exception, StopError) and seen == {"siblings": True, "chain": True, "refine": False}
    runner.invoke(app, ["reproduce", "--out", str(tmp_path), "--jobs", "1"])
    assert seen == {"siblings": False, "chain": False, "refine": True}


def test_a_linear_solver_ipopt_cannot_load_is_refused_before_the_study(tmp_path):
    """Without HSL's library, ma27 fails every IPOPT solve (Invalid_Option): the CLI says so, exit 2, at once."""
    from mjhop.ocp.options import check_linear_solver

    check_linear_solver("mumps")
    try:
        check_linear_solver("ma27")
    except ValueError:
        pass
    else:
        pytest.skip("HSL is installed here")
    res = runner.invoke(app, ["reproduce", "--out", str(tmp_path), "--linear-solver", "ma27", "--jobs", "1"])
    assert res.exit_code == 2 and "libhsl.so" in res.output and len(res.output.strip().splitlines()) == 1
