"""Tables of a study's saved results: every optimum against the paper, the winners, the MuJoCo validation.

Pure functions of solutions and of the check/validation records that `mjhop.studies.reproduce` caches, so that
`mjhop.studies.reproduce` and `mjhop.present.report` draw the same tables from the same files.
"""

from __future__ import annotations

import csv
import io
import json
from importlib.resources import files

from mjhop.model.params import ACTUATORS, COST_FUNCTIONS, TRANSMISSIONS
from mjhop.solution import Solution, cheaper
from mjhop.verify import verdicts
from mjhop.verify.verdicts import REPLAY, cost_errors

TOLERANCE = 1.10  # a free optimum should cost at most 1.10 x the paper's


def published() -> dict:
    """The paper's Tables 2-3 (cost, k, n per transmission, actuator and cost function)."""
    data = json.loads(files("mjhop.data").joinpath("published.json").read_text())
    return {k: v for k, v in data.items() if not k.startswith("_")}


def summary_rows(solutions, fixed, checks, pub) -> list[dict]:
    rows = []
    for t in TRANSMISSIONS:
        for a in ACTUATORS:
            for c in COST_FUNCTIONS:
                name = f"{t}-{a}-{c}"
                s = solutions.get(name)
                if s is None:
                    rows.append({"problem": name, "converged": False, "status": "missing"})
                    continue
                shares = s.breakdown.losses()
                chk = checks.get(name, {})
                row = {
                    "problem": name,
                    "transmission": t,
                    "actuator": a,
                    "cost_fn": c,
                    "converged": s.converged,
                    "status": s.status,
                    "cost": s.cost,
                    "cost_exact": s.cost_exact,
                    "k": s.k,
                    "n": s.n,
                    "n_r": s.n_r,
                    "period": s.period,
                    "damping_share": shares["damping"],
                    "friction_share": shares["friction"],
                    "impact_share": shares["impact"],
                    "positive_work": s.breakdown.positive_work,
                    "thermal": s.breakdown.thermal,
                    "energy_residual_rel": s.breakdown.residual_rel,
                    "starts_converged": sum(r.converged for r in s.starts),
                    "starts": len(s.starts),
                    "reint_apex_error": chk.get("apex_error"),
                    "reint_cost_error": chk.get("cost_rel_error"),
                    "feasible": s.feasible,
                    "max_violation": s.max_violation,
                    "origin": s.trajectory.label,
                }
                paper = pub.get(t, {}).get(a, {}).get(c)
                if paper:
                    f = fixed.get(name)
                    row.update(
                        {
                            "paper_cost": paper["cost"],
                            "paper_k": paper["k"],
                            "paper_n": paper["n"],
                            "cost_ratio": s.cost / paper["cost"],
                            "cost_at_paper_design": f.cost if f and f.converged else None,
                            "paper_design_ratio": (f.cost / paper["cost"]) if f and f.converged else None,
                        }
                    )
                rows.append(row)
    return rows


def _fmt(v, spec=".4g"):
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "**NO**"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def winners(solutions: dict[str, Solution], pub: dict) -> list[dict]:
    """The cheaper actuator per (transmission, cost function), ours and the paper's."""
    out = []
    for t in TRANSMISSIONS:
        for c in COST_FUNCTIONS:
            pea, sea = solutions.get(f"{t}-pea-{c}"), solutions.get(f"{t}-sea-{c}")
            ours, basis = cheaper(pea, sea)
            paper = None
            if t in pub:
                paper = "PEA" if pub[t]["pea"][c]["cost"] < pub[t]["sea"][c]["cost"] else "SEA"
            out.append(
                {
                    "transmission": t,
                    "cost_fn": c,
                    "ours": ours,
                    "paper": paper,
                    "basis": basis,
                    "pea": pea.cost if pea else None,
                    "sea": sea.cost if sea else None,
                }
            )
    return out


def summary_markdown(rows: list[dict], solutions: dict[str, Solution], pub: dict) -> str:
    lines = ["# mjhop reproduce: summary", ""]
    conv = sum(1 for r in rows if r.get("converged"))
    lines.append(
        f"{conv} of {len(rows)} problems converged. Costs in m0 g l0 (smoothed objective; exact = "
        "unsmoothed integrand on the same trajectory), k in m0 g/l0, n = n_r n_l in rad/l0."
    )
    lines += ["", "## All optima", ""]
    head = [
        "problem",
        "conv.",
        "cost",
        "exact",
        "k",
        "n",
        "period",
        "damping",
        "friction",
        "impact",
        "residual",
        "starts ok",
        "re-int apex err",
        "re-int cost err",
    ]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if "cost" not in r:
            lines.append(f"| {r['problem']} | **NO** ({r['status']}) |" + " |" * (len(head) - 2))
            continue
        lines.append(
            "| "
            + " | ".join(
                [
                    r["problem"],
                    _fmt(r["converged"]),
                    _fmt(r["cost"]),
                    _fmt(r["cost_exact"]),
                    _fmt(r["k"], ".3g"),
                    _fmt(r["n"], ".4g"),
                    _fmt(r["period"], ".3f"),
                    _fmt(r["damping_share"], ".0%"),
                    _fmt(r["friction_share"], ".0%"),
                    _fmt(r["impact_share"], ".0%"),
                    _fmt(r["energy_residual_rel"], ".1e"),
                    f"{r['starts_converged']}/{r['starts']}",
                    *(
                        ("not run", "not run")
                        if r["reint_apex_error"] is None and r["reint_cost_error"] is None
                        else (_fmt(r["reint_apex_error"], "+.1e"), _fmt(r["reint_cost_error"], "+.1e"))
                    ),
                ]
            )
            + " |"
        )
    lines += ["", "## Against the paper (12 published problems)", ""]
    head = ["problem", "cost", "paper", "ratio", "k (paper)", "n (paper)", "cost at paper's k, n", "ratio", "verdict"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if "paper_cost" not in r:
            continue
        ratio = r["cost_ratio"]
        verdict = _verdict(ratio) if r["converged"] else _unconverged_verdict(r)
        lines.append(
            "| "
            + " | ".join(
                [
                    r["problem"],
                    _fmt(r["cost"]),
                    _fmt(r["paper_cost"]),
                    _fmt(ratio, ".3f"),
                    f"{_fmt(r['k'], '.3g')} ({_fmt(r['paper_k'], '.3g')})",
                    f"{_fmt(r['n'], '.4g')} ({_fmt(r['paper_n'], '.4g')})",
                    _fmt(r["cost_at_paper_design"]),
                    _fmt(r["paper_design_ratio"], ".3f"),
                    verdict,
                ]
            )
            + " |"
        )
    lines += ["", "## Which actuator wins", ""]
    lines += ["| transmission | cost fn | PEA | SEA | ours | paper | agree |", "|---|---|---|---|---|---|---|"]
    for w in winners(solutions, pub):
        agree = "–" if w["paper"] is None or w["ours"] is None else ("yes" if w["ours"] == w["paper"] else "**NO**")
        ours = w["ours"] or "–"
        if w["basis"] == "feasible design":
            ours += " (its feasible design; its optimum did not converge)"
        lines.append(
            f"| {w['transmission']} | {w['cost_fn']} | {_fmt(w['pea'])} | {_fmt(w['sea'])} | "
            f"{ours} | {w['paper'] or '(not published)'} | {agree} |"
        )
    return "\n".join(lines) + "\n"


def _unconverged_verdict(row: dict) -> str:
    if row.get("feasible"):
        return f"**unconverged**; the cost is a feasible design's ({row['origin']}): an upper bound, not an optimum"
    return "**unconverged** (not an optimum)"


def _verdict(ratio: float) -> str:
    """A converged optimum's cost against the paper's."""
    return "lower than paper" if ratio < 1 else ("within 10 %" if ratio <= TOLERANCE else "**above 1.10x**")


def validation_markdown(solutions: dict[str, Solution], validation: dict[str, dict]) -> str:
    """The MuJoCo validation table: one open-loop hop, callback (smoothed friction) and native actuation."""
    lines = [
        "",
        "## MuJoCo validation (one open-loop hop from the optimum's apex)",
        "",
        f"Pass: apex within {REPLAY['apex']:.1%} of the optimiser's, every cost within {REPLAY['cost']:.0%}, "
        f"energy books closed to {REPLAY['energy_residual']:g} of the positive motor work, and the optimum "
        "converged (an unconverged one never passes). Cost errors are of the "
        "exact (unsmoothed) costs against the optimiser's exact costs of the same trajectory. An unconverged "
        "optimum's own discretisation error is uncontrolled: see its re-integration error above. The last "
        "column is how far the native form (MuJoCo's Coulomb frictionloss) departs from the callback form "
        "(the optimiser's smoothed friction): its cost minus the callback's, relative.",
        "",
    ]
    head = [
        "problem",
        "conv.",
        "actuation",
        "dt",
        "apex err",
        "cost err",
        "worst other cost err",
        "energy residual",
        "td foot v (opt)",
        "warnings",
        "pass",
        "native vs callback",
    ]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, sol in solutions.items():
        entry = validation.get(name, {})
        for form in ("callback", "native"):
            v = entry.get(form)
            if not v or "apex_error" not in v:
                what = f"failed: {v.get('failure')}" if v else "not run"
                lines.append(f"| {name} | {_fmt(sol.converged)} | {form} | – | {what} |" + " |" * (len(head) - 5))
                continue
            errs = cost_errors(v)
            own = errs[sol.problem.cost_fn]
            other = max((abs(e) for k, e in errs.items() if k != sol.problem.cost_fn), default=0.0)
            ok = validation_passes(v, converged=sol.converged)
            lines.append(
                "| "
                + " | ".join(
                    [
                        name,
                        _fmt(sol.converged),
                        form,
                        _fmt(v["timestep"], ".2g"),
                        _fmt(v["apex_error"], "+.1e"),
                        _fmt(own, "+.2%"),
                        _fmt(other, ".2%"),
                        _fmt(v["energy_residual"], "+.1e"),
                        f"{v['touchdown_foot_velocity']:+.4f} ({v['touchdown_foot_velocity_opt']:+.4f})",
                        ", ".join(v["warnings"]) or "–",
                        "yes" if ok else "**NO**",
                        _departure(entry, form),
                    ]
                )
                + " |"
            )
    return "\n".join(lines) + "\n"


def validation_passes(v: dict | None, *, converged: bool) -> bool:
    """`verdicts.replay` on one validation record (apex, every cost, energy residual, convergence)."""
    return verdicts.replay(v, converged=converged).passes


def _departure(entry: dict, form: str) -> str:
    cb, nat = entry.get("callback", {}), entry.get("native", {})
    if form != "native" or "cost_sim" not in cb or "cost_sim" not in nat:
        return ""
    return _fmt((nat["cost_sim"] - cb["cost_sim"]) / cb["cost_sim"], "+.2%")


def to_csv(rows: list[dict]) -> str:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys)
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def sweep_markdown(quantity: str, cost_fns, points, crossovers, agreement: list[dict], mujoco_checks=()) -> str:
    """The sweep's optimal costs (an unconverged one as its feasible design's bound or its attempt), its
    crossovers, its agreement with `mjhop reproduce` at the paper's cases, and MuJoCo's confirmation
    (`confirm.Comparison`s)."""
    head = " | ".join(f"PEA {c} | SEA {c}" for c in cost_fns)
    lines = [
        f"## Optimal cost along {quantity} [m0 g l0]",
        "",
        "(not converged, not an optimum: <= a feasible design's cost, an upper bound on the optimum; in "
        "parentheses an attempt that is not a hop)",
        "",
        f"| {quantity} | {head} |",
        "|---|" + "---|---|" * len(cost_fns),
    ]
    for p in points:
        cells = [_sweep_cell(p.solutions.get(f"{a}-{c}")) for c in cost_fns for a in ACTUATORS]
        lines.append(f"| {p.value:.4g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Crossover (C_PEA = C_SEA)",
        "",
        "| cost | crossover | bracket | PEA k, n | SEA k, n | note |",
        "|---|---|---|---|---|---|",
    ]
    for x in crossovers:
        value = "none" if x.value is None else f"{x.value:.4g}" if x.basis == "optima" else "in the bracket"
        bracket = "" if x.bracket is None else f"{x.bracket[0]:.4g} - {x.bracket[1]:.4g}"
        designs = [
            "" if d is None else f"{d['k_lo']:.3g}, {d['n_lo']:.4g} / {d['k_hi']:.3g}, {d['n_hi']:.4g}"
            for d in (x.pea, x.sea)
        ]
        lines.append(f"| {x.cost_fn} | {value} | {bracket} | {designs[0]} | {designs[1]} | {x.note} |")
    if agreement:
        lines += [
            "",
            "## The paper's cases: sweep vs `mjhop reproduce`",
            "",
            "| case | problem | sweep | reproduce | difference | both converged |",
            "|---|---|---|---|---|---|",
        ]
        for r in agreement:
            both = "yes" if r["converged"] else "no"
            lines.append(
                f"| {r['case']} ({quantity} {r['value']:g}) | {r['problem']} | {r['sweep']:.4g} | "
                f"{r['reproduce']:.4g} | {r['relative']:+.2%} | {both} |"
            )
    if mujoco_checks:
        lines += [
            "",
            "## MuJoCo on either side of each crossover",
            "",
            "cost of each optimum's own cost function: optimiser / one open-loop MuJoCo hop / mean of the "
            "tracked hops (hops sustained)",
            "",
            "| where | PEA | SEA | cheaper (optimiser) | MuJoCo agrees |",
            "|---|---|---|---|---|",
        ]
        for c in mujoco_checks:
            cells = [
                f"{e.optimiser:.4g} / {e.open_loop:.4g} / {e.tracking:.4g} ({e.tracking_hops})" for e in (c.pea, c.sea)
            ]
            cheaper = {1: "SEA", -1: "PEA", 0: "?"}[c.sign("optimiser")]
            lines.append(f"| {c.label} | {cells[0]} | {cells[1]} | {cheaper} | {'yes' if c.confirmed else '**no**'} |")
    return "\n".join(lines) + "\n"


def _sweep_cell(s: Solution | None) -> str:
    if s is None:
        return "-"
    if s.converged:
        return f"{s.cost:.4g}"
    return f"<= {s.cost:.4g}" if s.feasible else f"({s.cost:.4g})"
