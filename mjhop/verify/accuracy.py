"""Whether an optimum is accurate, and what is done where it is not: the re-integration record of an optimum
(`mjhop.verify.integrate`, as the studies cache it) and the refinement on a finer mesh of a converged optimum
that misses the requirement (`verdicts.REINTEGRATION`): uniformly finer where it misses by much
(`verdicts.REINTEGRATION_UNIFORM`), then locally. The studies keep the records in their folder
(`mjhop.studies.pipeline`); nothing here reads or writes files but the solution it is given the path of."""

from __future__ import annotations

import concurrent.futures as cf
import math
import threading
from collections.abc import Mapping
from dataclasses import asdict, replace

from mjhop.ocp import mesh
from mjhop.ocp.fallbacks import LocalTry, refine_locally_many, refine_locally_tried, refine_many
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.tasks import Progress
from mjhop.solution import Solution, load
from mjhop.verify import verdicts
from mjhop.verify.integrate import reintegrate

CHECK_COMPUTATION = "integrate.reintegrate(rtol=1e-10, atol=1e-12)"
"""What a cached re-integration was computed by (part of its fingerprint)."""


def check(solution: Solution) -> dict:
    """The re-integration of one solution as a dict, or {"error": ...} where it fails."""
    try:
        return asdict(reintegrate(solution))
    except RuntimeError as exc:
        return {"error": str(exc)}


def check_file(path: str) -> dict:
    """`check` of the solution saved at `path` (what a process pool is sent: a path, not the solution)."""
    return check(load(path))


def miss(record: dict, bounds: Mapping[str, float] = verdicts.REINTEGRATION) -> float:
    """`verdicts.reintegration_miss` of a re-integration record against `bounds` (the requirement unless
    given); inf where it failed or is not there."""
    if "apex_error" not in record:
        return math.inf
    return verdicts.reintegration_miss(record["apex_error"], record["cost_rel_error"], bounds)


def verdict(record: dict, *, converged: bool) -> verdicts.Verdict:
    """`verdicts.reintegration` of a re-integration record; a record without errors (the re-integration failed,
    or none was made) misses with its error."""
    if "apex_error" not in record:
        failure = (f"re-integration failed: {record.get('error', 'no record')}",)
        return verdicts.Verdict("re-integration", converged, failure, verdicts.REINTEGRATION)
    return verdicts.reintegration(record["apex_error"], record["cost_rel_error"], converged=converged)


def far_miss(record: dict) -> float:
    """`miss` against the bounds beyond which an optimum is first refined uniformly
    (`verdicts.REINTEGRATION_UNIFORM`)."""
    return miss(record, verdicts.REINTEGRATION_UNIFORM)


def needs_finer_mesh(solution: Solution, record: dict) -> bool:
    """Whether a solution is a converged optimum whose re-integration `record` misses the requirement by so much
    that it is solved again on a uniformly finer mesh first (`far_miss`)."""
    return solution.converged and far_miss(record) >= 1


def inaccurate(solution: Solution, record: dict) -> bool:
    """Whether a solution is a converged optimum whose re-integration `record` misses the requirement."""
    return solution.converged and miss(record) >= 1


def refine(
    solutions: dict[str, Solution],
    checks: dict[str, dict],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> dict[str, tuple[Solution, dict]]:
    """{key: (refined optimum, its re-integration)} for each converged optimum of `solutions` whose check misses
    the accuracy requirement by much (`needs_finer_mesh`), solved again on the finer mesh (`fallbacks.refine_many`)
    and, where the best so far still misses, on its mesh refined locally (`fallbacks.refine_locally_many`, up
    to `options.local_refine_rounds` times): each where the refined optimum converged and its own re-integration
    misses by less than the best so far. Then each converged optimum that still misses the requirement, and each
    that meets it where its mesh refines locally, is refined locally toward it (`toward_requirement`).

    With a pool, each optimum goes through these steps in a thread of its own, all submitting to the pool: an
    optimum's refinements depend on its own results only, so the result is the same, and one optimum's long
    chain (in a whole study knee SEA C_therm's: a 25 s solve on the finer mesh, a final try stopping at its
    limit, then another one) no longer holds the other optima's next steps back while a worker idles."""
    if pool is None or len(solutions) < 2:
        return _refine_together(solutions, checks, options, jobs=jobs, pool=pool, progress=progress)
    summed = SummedProgress(progress) if progress else None
    keys = sorted(solutions, key=lambda key: _chain_order(solutions[key], checks.get(key, {})))
    with cf.ThreadPoolExecutor(min(len(keys), MAX_CHAINS)) as threads:
        chains = [
            threads.submit(
                _refine_together,
                {key: solutions[key]},
                checks,
                options,
                pool=pool,
                progress=summed.part(key) if summed else None,
            )
            for key in keys
        ]
        return {key: got for chain in chains for key, got in chain.result().items()}


MAX_CHAINS = 32  # chains at once, each a thread that mostly waits on the pool: the cap for a study of many optima


def _chain_order(solution: Solution, record: dict) -> tuple[bool, bool]:
    """Sort key that starts the longest chains first: an optimum refined on the finer mesh first, then one that
    misses the requirement (its final tries), then the rest."""
    return (not needs_finer_mesh(solution, record), not inaccurate(solution, record))


class SummedProgress:
    """The progress of several threads as one bar per stage: each thread reports through its own `part`, and the
    stage's done and total are the sums over the threads."""

    def __init__(self, progress: Progress):
        self._progress = progress
        self._lock = threading.Lock()
        self._parts: dict[tuple[str, str], tuple[int, int]] = {}

    def part(self, key: str) -> Progress:
        def report(stage: str, done: int, total: int) -> None:
            with self._lock:
                self._parts[key, stage] = (done, total)
                counts = [v for (_, s), v in self._parts.items() if s == stage]
                self._progress(stage, sum(d for d, _ in counts), sum(t for _, t in counts))

        return report


def _refine_together(
    solutions: dict[str, Solution],
    checks: dict[str, dict],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> dict[str, tuple[Solution, dict]]:
    """`refine` of `solutions` in this thread, the optima's steps in rounds over all of them."""
    todo = [s for key, s in solutions.items() if needs_finer_mesh(s, checks.get(key, {}))]
    key_of = {s.name: key for key, s in solutions.items()}
    best = {key_of[s.name]: (s, checks.get(key_of[s.name], {})) for s in todo}
    out = {}

    def keep_better(refined: dict[str, Solution]) -> None:
        for problem_name, new in refined.items():
            key = key_of[problem_name]
            record = check(new)
            if far_miss(record) < far_miss(best[key][1]):
                best[key] = out[key] = (new, record)

    keep_better(refine_many(todo, options, jobs=jobs, pool=pool, progress=progress))
    for _ in range(options.local_refine_rounds if options.refine_grid is not None else 0):
        still = [sol for sol, record in best.values() if far_miss(record) >= 1]
        if not still:
            break
        keep_better(refine_locally_many(still, options, jobs=jobs, pool=pool, progress=progress))
    if options.refine_grid is not None:  # None: no refinement at all (`mjhop reproduce --no-refine`)
        current = {key: (s, checks.get(key, {})) for key, s in solutions.items()} | best
        out.update(toward_requirement(current, options, jobs=jobs, pool=pool, progress=progress))
    return out


FINAL_SPARE = 0.3
"""The third of the `FINAL_TRIES` leaves the intervals whose error estimate is at least this share of the worst
whole. Why: the worst interval can hold a switch of the sharp friction sign that the refined NLP does not
converge through, while the errors that miss sit elsewhere. The knee PEA C_therm optimum's worst interval
(estimate 0.077, in flight up: the leg's stick-slip, which does not move the body's ballistic apex) split in
four stopped at 5000 iterations; with it left whole and the intervals from 1 % to 30 % of the worst split, the
release converged in 34 iterations and met the requirement (apex -1.07e-4 -> -3.0e-5). The re-integration, not
the estimate, judges the result."""

FINAL_TRIES: tuple[LocalTry, ...] = (
    LocalTry(),
    LocalTry(rescaled=True),
    LocalTry(below=FINAL_SPARE),
    LocalTry(share=0.1, split=2),
    LocalTry(share=0.1, split=2, rescaled=True),
)
"""The local refinements toward the requirement, in the order they are tried within a round
(`toward_requirement`): every interval from 1 % of the worst estimate split in four, with MUMPS's scaling as the
options have it and the other way round; the same with the worst left whole (`FINAL_SPARE`); then only the
intervals from 10 % of the worst, each halved, under either scaling. Why the halving: from a knee SEA C_therm
optimum on 72/60/72 (0.5822, refined from a barrier of 1e-4) the splits in four stop at their limit (20 CPU s)
under either scaling, while halving its three worst intervals converges in about 3 s and, round after round,
meets the requirement in three rounds (apex -4.8e-4 -> -2.5e-5) at a cost 0.4 % lower. No polish: where the
knee's friction needs one, it took 112-352 s."""


CONVERGENCE_SPLIT = (0.1, 0.5)
"""An optimum that meets the requirement is refined once too (`toward_requirement`) where its first try splits
a share of its intervals within these bounds (`mesh.split_share`): the error then concentrates over a stretch
of the hop, the refined NLP stays small and a cheaper optimum can hide in the unresolved intervals. Measured on
the optima of a whole study: the frictionless SEA optima on 48/40/48 (a quarter to a third split) fall 7.7 %
(C_el), 2.3 % (C_mech) and 3.5 % (C_therm) in one call of 3-18 s each, the spring going to its bound k = 1000
(a stiff spring's fast flight oscillation is what the uniform mesh does not resolve), re-integrated to 1e-8 of
the apex. Where the error is spread over the hop (most PEA optima, every interval split) the finer mesh moves
the cost by at most 0.5 %, at four times the NLP; where a few intervals hold it (1-5 % split: the knee's
stick-slip) the call ran out its 20 CPU s (knee PEA C_el) or moved the cost by -0.11 to +0.04 % (knee PEA and
SEA C_mech, ballscrew SEA C_mech)."""


def toward_requirement(
    current: dict[str, tuple[Solution, dict]],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> dict[str, tuple[Solution, dict]]:
    """{key: (refined optimum, its re-integration)} for the optima of `current` ({key: (solution, its re-integration)})
    that miss the requirement by little (`far_miss` below 1), and of those that meet it where the refinement is local
    (`CONVERGENCE_SPLIT`: their first round is the first try alone), each solved again on its mesh refined locally: per
    round, the `FINAL_TRIES` in order until one converges to a result no dearer than the best so far by more than `tol`
    (below; `fallbacks.refine_locally_tried`, one IPOPT call each on `options.final_release`, or on
    `options.single_release` where it is the optimum's only try; an optimum's next round
    starts with the try that worked last), up to `options.final_rounds` rounds, each from the last round's result while
    that misses the requirement (an optimum within it gets one round: in a whole study a second one moved none of the
    frictionless SEA optima by 1e-3, at 7-46 s each, and frictionless PEA C_mech by -0.45 %, 16 s on 652 intervals,
    while the accuracy stage grew from 331 to 420 s).

    A result is compared with the best so far (at first the optimum itself) by its cost, the optimum's own
    re-integrated cost error, or the requirement's cost bound where that is larger (`tol`: a smaller move is
    within the accuracy required), telling the same optimum resolved (cost within `tol`) from another one that a
    finer mesh opens. It is kept where it converged, misses by little (`far_miss` below 1) and either is the
    same optimum missing the requirement by less or is another optimum cheaper by more than `tol`: the study
    reports the cheapest accurate optimum it finds, and a finer mesh is where the ballscrew SEA C_el and C_therm
    optima fall 8.6 and 8.3 % to the spring's bound k = 1000 (re-integrated to 1e-4 and confirmed by MuJoCo). A
    try that reaches another, dearer optimum counts as one that did not converge: the round goes on to its next
    try. Why: a try stops at its CPU-time limit, so whether a slow one converges depends on the machine's speed;
    from the knee SEA C_therm optimum that the uniform refinement reaches from a barrier of 1e-4 (0.5822 on
    72/60/72), the third try stopped at its limit after 894 iterations on one machine, and the halving after it
    went on to 0.5799 within the requirement, while on a faster one it converged after 1101 iterations in 19.8
    CPU s to 0.5830 (+0.14 %) and, a dearer optimum ending the refinement there, the study failed its accuracy
    check. On the knee and ballscrew SEA C_mech optima, whose error sits in the friction's stick-slip, one or two
    calls of 6-11 s met the requirement; the knee SEA C_el optimum met it in two rounds of about 2 s without
    MUMPS's scaling (cost error -3.6e-3 -> -7.4e-5). Why six rounds: where a finer mesh keeps opening cheaper
    optima, each round may keep one that still misses; ballscrew SEA C_therm's refinement went 0.061692 (72/46/150,
    apex -1.0e-4) -> 0.061457 -> 0.061293 (apex -1.21e-4) in rounds 2-4 and met the requirement in round 6
    (0.061108 on 96/52/168, apex -5.8e-6), rounds 5 and 6 taking 9 s."""
    if not options.final_release.max_cpu_s:
        return {}
    short = {key for key, (s, r) in current.items() if far_miss(r) < 1 and inaccurate(s, r)}
    local = {key for key, (s, r) in current.items() if _accurate_and_local(s, r)}
    todo = {key: current[key] for key in sorted(short | local)}
    if not todo:
        return {}
    final_options = replace(options, release=options.final_release)
    lone_options = replace(options, release=options.single_release)  # a lone try has no next one to give way to
    key_of = {s.name: key for key, (s, _) in todo.items()}
    best = dict(todo)
    starts = {key: s for key, (s, _) in todo.items()}
    order = {key: FINAL_TRIES if key in short else FINAL_TRIES[:1] for key in todo}

    def tol(key: str) -> float:
        return max(abs(todo[key][1]["cost_rel_error"]), verdicts.REINTEGRATION["cost"])

    def not_dearer(name: str, new: Solution) -> bool:
        key = key_of[name]
        return new.cost / best[key][0].cost - 1.0 <= tol(key)

    for _ in range(options.final_rounds):
        tries = {s.name: order[key] for key, s in starts.items()}
        lone = {name: lone_options for name, t in tries.items() if len(t) == 1}
        refined = refine_locally_tried(
            starts.values(),
            tries,
            final_options,
            jobs=jobs,
            pool=pool,
            progress=progress,
            accept=not_dearer,
            own_options=lone,
        )
        starts = {}
        for name, (new, how) in refined.items():
            key = key_of[name]
            order[key] = (how, *(t for t in FINAL_TRIES if t != how))
            kept, kept_record = best[key]
            change = new.cost / kept.cost - 1.0
            record = check(new)
            if far_miss(record) < 1 and (change < -tol(key) or miss(record) < miss(kept_record)):
                best[key] = (new, record)
            if miss(record) >= 1:
                starts[key] = new
        if not starts:
            break
    return {key: got for key, got in best.items() if got[0] is not todo[key][0]}


def refinable(solution: Solution, record: dict) -> bool:
    """Whether `refine` solves this optimum again, given its re-integration `record`: it misses the requirement
    (`inaccurate`), or it is a converged optimum within it whose refinement splits a stretch of the hop
    (`CONVERGENCE_SPLIT`)."""
    return inaccurate(solution, record) or _accurate_and_local(solution, record)


def _accurate_and_local(solution: Solution, record: dict) -> bool:
    """Whether a converged optimum meets the requirement and its refinement splits a stretch of the hop
    (`CONVERGENCE_SPLIT`): such an optimum gets one local refinement (`toward_requirement`)."""
    return solution.converged and miss(record) < 1 and _refines_locally(solution)


def _refines_locally(solution: Solution) -> bool:
    first = FINAL_TRIES[0]
    lo, hi = CONVERGENCE_SPLIT
    return lo <= mesh.split_share(solution, share=first.share, split=first.split, below=first.below) <= hi
