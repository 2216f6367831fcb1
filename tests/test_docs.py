"""The published studies in docs/ were computed from the optima that ship in models/optima."""

from __future__ import annotations

import inspect
import json
from dataclasses import replace
from pathlib import Path

from mjhop.sim import identify, lqr
from mjhop.solution import load, load_dir
from mjhop.studies import adaptive, floor, stability
from mjhop.studies import robustness as rb
from mjhop.studies.tuning import WeightTuning
from mjhop.verify.verdicts import ROBUSTNESS, cost_increase_met, steady_p95_met
from tests.conftest import OPTIMA

DOCS = Path(__file__).resolve().parent.parent / "docs"


def test_the_robustness_study_is_of_the_shipped_optima():
    """Every row of docs/robustness/robustness.json names the content hash of the optimum it was computed
    from and the fingerprint of each controller's code: a row of a superseded optimum or of a changed
    controller fails here (regenerate with tools/robustness_study.py, which recomputes only what changed)."""
    rows = json.loads((DOCS / "robustness" / "robustness.json").read_text())
    sols = load_dir(OPTIMA)
    shipped = {name: sol.content_sha256() for name, sol in sols.items()}
    assert set(rows) == set(shipped)
    stale = [name for name, row in rows.items() if row.get("content_sha256") != shipped[name]]
    assert not stale, f"computed on superseded optima: {stale}"
    code = {mode: rb.controller_fingerprint(mode) for mode in rb.MODES}
    old = [name for name, row in rows.items() if row.get("controllers") != code]
    assert not old, f"computed with another controller's code: {old}"
    summarised = [n for n, row in rows.items() if row.get("summary_code") != rb.summary_fingerprint()]
    assert not summarised, f"Monte Carlo numbers summarised by other code than today's: {summarised}"
    tuning = WeightTuning().record()
    retuned = [n for n, row in rows.items() if {k: row.get("lqr_weights", {}).get(k) for k in tuning} != tuning]
    assert not retuned, f"the LQR's weight was picked with other tuning settings: {retuned}"

    def over_cost_bound(name, row):
        spent = row["monte_carlo"]["lqr"]["cost_per_energy_increase_median"]
        return not cost_increase_met(spent, name.rsplit("-", 1)[1])

    floorless = [
        n
        for n, row in rows.items()
        if over_cost_bound(n, row)
        and ((of := (row.get("cost_floor") or {}).get("of", [None]))[0] != shipped[n] or of[-1] != floor.COMPUTATION)
    ]
    assert not floorless, (
        f"a cost over its bound without the shipped optimum's cost floor of today's computation: {floorless}"
    )
    unknown = [n for n, row in rows.items() if _needs_the_hopper_known(n, row) and not _known_of(row, sols[n])]
    assert not unknown, (
        f"a cost over its bound, its floor within it, without the known-hopper measurement of today's code: {unknown}"
    )
    unlearned = [n for n, row in rows.items() if _needs_the_hopper_known(n, row) and not _identified_of(row, sols[n])]
    assert not unlearned, (
        f"a cost over its bound, its floor within it, without the identified-hopper measurement of today's code: "
        f"{unlearned}"
    )
    unladdered = [n for n, row in rows.items() if not _on_its_resolution_ladder(row["nominal"]["lqr"])]
    assert not unladdered, f"a nominal check under the LQR not at the step its ladder resolves: {unladdered}"
    misstepped = [n for n, row in rows.items() if not _monte_carlo_at_its_step(row)]
    assert not misstepped, f"a Monte Carlo not at the step `robustness.monte_carlo_step` gives: {misstepped}"
    measure = rb.measurement_fingerprint()
    remeasure = [n for n, row in rows.items() if row["multipliers"].get("measure") != measure]
    assert not remeasure, f"multipliers measured by other code than today's: {remeasure}"
    coarse = [
        n
        for n, row in rows.items()
        if {row["multipliers"].get(f"{m} MuJoCo timestep") for m in ("tracking", "lqr")}
        != {stability.CLOSED_LOOP_TIMESTEP}
    ]
    assert not coarse, f"a closed-loop multiplier at another step than CLOSED_LOOP_TIMESTEP: {coarse}"
    over_p95 = [n for n, row in rows.items() if not steady_p95_met(row["monte_carlo"]["lqr"]["apex_error_p95_steady"])]
    sideless = [n for n in over_p95 if "p95_sides" not in rows[n]]
    assert not sideless, f"a steady p95 over its bound without its p95 by side: {sideless}"
    assert (DOCS / "robustness" / "robustness.md").read_text().count("|") > 100


def test_the_lqr_trade_off_is_of_todays_lqr_and_optima():
    """docs/robustness/lqr_tradeoff.md names the fingerprint of the LQR code it ran and the content hash of each
    optimum it ran on: a changed LQR or optimum fails here (regenerate with tools/lqr_tradeoff.py)."""
    import re

    text = (DOCS / "robustness" / "lqr_tradeoff.md").read_text()
    assert f"LQR code: `{rb.controller_fingerprint('lqr')}`" in text
    named = re.findall(r"([a-z]+-[a-z]+-[a-z]+) `([0-9a-f]{64})`", text.split("Optima (content hashes", 1)[1])
    assert named, "the trade-off names no optimum's content hash"
    stale = [name for name, sha in named if load(OPTIMA / f"{name}.json").content_sha256() != sha]
    assert not stale, f"the trade-off was run on other optima than models/optima's: {stale}"


def _needs_the_hopper_known(name: str, row: dict) -> bool:
    """A cost over its bound whose floor is within it: only the LQR along each draw's own optimum
    (`floor.known_hopper`) says whether the bound is in a controller's reach."""
    cost_fn = name.rsplit("-", 1)[1]
    least = (row.get("cost_floor") or {}).get("median_increase")
    spent = row["monte_carlo"]["lqr"]["cost_per_energy_increase_median"]
    return not cost_increase_met(spent, cost_fn) and least is not None and cost_increase_met(least, cost_fn)


def _known_of(row: dict, sol) -> bool:
    """Whether a row's known-hopper measurement is of this optimum, floor computation and runs (the LQR's code,
    weight and Monte Carlo step: `robustness.study_fingerprint`), summary and floor code."""
    known = row.get("known_hopper") or {}
    return "of" in known and known["of"] == _known_key(row, sol, known)


def _identified_of(row: dict, sol) -> bool:
    """Whether a row's identified-hopper measurement is of the known hopper's inputs (`_known_of`) and of
    today's identification and adaptive study."""
    learned = row.get("identified_hopper") or {}
    return "of" in learned and learned["of"] == [
        *_known_key(row, sol, learned),
        rb.code_fingerprint(inspect.getsource(identify), inspect.getsource(adaptive)),
    ]


def _known_key(row: dict, sol, measured: dict) -> list:
    options = rb.StudyOptions(
        mode="lqr",
        hops=measured["hops"],
        timestep=row["monte_carlo_step"]["timestep"],
        weights=replace(lqr.Weights(), scale=row["lqr_weights"]["scale"]),
    )
    return [
        sol.content_sha256(),
        measured["draws"],
        floor.COMPUTATION,
        rb.study_fingerprint(sol, options),
        rb.summary_fingerprint(),
        rb.code_fingerprint(inspect.getsource(floor)),
    ]


def _on_its_resolution_ladder(run: dict) -> bool:
    """Whether a nominal LQR check was made at the step `robustness.resolved_nominal` picks from the runs it
    records: its ladder halves from NOMINAL_TIMESTEP, and the rule applied to those runs alone (a run it would
    need and lacks fails) gives the check's step and its "resolved"."""
    ladder = run.get("ladder") or []
    if [r["timestep"] for r in ladder] != [rb.NOMINAL_TIMESTEP / 2**j for j in range(len(ladder))]:
        return False
    options = rb.StudyOptions(mode="lqr", hops=int(ROBUSTNESS["nominal_hops"]), timestep=rb.NOMINAL_TIMESTEP)
    try:
        again = rb.resolved_nominal(None, options, run)
    except AttributeError:  # it would make a run the row lacks (on no solution)
        return False
    return (again["timestep"], again["resolved"]) == (run["timestep"], run["resolved"])


def _monte_carlo_at_its_step(row: dict) -> bool:
    """Whether a row's LQR Monte Carlo ran at the step `robustness.monte_carlo_step` picks from the nominal runs
    the row records, by today's rule (`robustness.recorded_monte_carlo_step`: a run it would need and lacks
    fails), and the open loop's and the baseline's at MONTE_CARLO_TIMESTEP."""
    ruled = rb.recorded_monte_carlo_step(row["nominal"]["lqr"], row.get("monte_carlo_step") or {})
    if ruled is None:
        return False
    ran = {mode: mc.get("timestep") for mode, mc in row["monte_carlo"].items()}
    return ran == {"open-loop": rb.MONTE_CARLO_TIMESTEP, "tracking": rb.MONTE_CARLO_TIMESTEP, "lqr": ruled}
