"""The paper's study end to end: 18 optima (resumable), the fixed-design model check (and the release of an
unconverged free problem from its fixed-design optimum), the accuracy check by re-integration (and the
refinement on a finer mesh of an optimum that misses it), the MuJoCo replay, and the summary against the
published numbers (summary.csv, summary.md).

Directory layout under OUT:
    <transmission>-<actuator>-<cost>.npz/.json   free optima
    fixed/<...>-k<k>-nr<n_r>.npz/.json          the 12 published problems at the paper's (k, n_r)
    checks.json                                  re-integration of every optimum
    validation.json                              one-hop MuJoCo replay of every optimum, callback and native
    summary.csv, summary.md
"""

from __future__ import annotations

import concurrent.futures as cf
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from mjhop.fileio import atomic_write_text
from mjhop.model.problem import Problem, all_problems, make_problem
from mjhop.ocp.fallbacks import chain_many, release_many
from mjhop.ocp.feasible import best_feasible
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import solve_many, warm_guesses
from mjhop.ocp.tasks import Progress, open_pool
from mjhop.sim.replay import ReplayOptions
from mjhop.solution import Solution, SolutionFileError, load, solution_path
from mjhop.studies.summary import published, summary_markdown, summary_rows, to_csv, validation_markdown
from mjhop.verify import accuracy


def fixed_problem(problem: Problem, paper: dict) -> Problem:
    """The problem with k and n_r held at the paper's optimum (n_r = n / n_l)."""
    n_r = max(1.0, paper["n"] / problem.params.transmission.n_l)
    return make_problem(
        problem.actuator, problem.cost_fn, problem.transmission, fix_k=paper["k"], fix_nr=n_r, params=problem.params
    )


@dataclass(frozen=True)
class ReproduceResult:
    solutions: dict[str, Solution]
    fixed: dict[str, Solution]
    checks: dict[str, dict]
    rows: list[dict]
    summary_markdown: str

    @property
    def all_converged(self) -> bool:
        return len(self.solutions) == 18 and all(s.converged for s in self.solutions.values())


def _load_existing(directory: Path, problems: list[Problem], *, unconverged: bool = False) -> dict[str, Solution]:
    """The saved converged solutions (and, with `unconverged`, the saved unconverged ones too)."""
    out = {}
    for p in problems:
        path = solution_path(directory, p)
        if path.exists():
            try:
                sol = load(path)
            except SolutionFileError:
                continue  # corrupt or foreign: solve again
            if sol.converged or unconverged:
                out[p.name] = sol
    return out


def _with_feasible_designs(directory: Path, solutions: dict[str, Solution], designs) -> dict[str, Solution]:
    """Each unconverged solution replaced (and saved) by the cheapest feasible design among it and the
    converged `designs` (`feasible.best_feasible`): saved optima of sibling problems on a resume that keeps
    unconverged problems, and the fixed-design optima (a design held at the paper's k, n_r satisfies the
    free problem's constraints)."""
    designs = list(designs)
    out = {}
    for name, sol in solutions.items():
        best = best_feasible(sol, designs)
        if best is not sol:
            best.save(directory)
        out[name] = best
    return out


def _solve_missing(problems, directory, existing, options, pool, progress, warm_from=None):
    missing = [p for p in problems if p.name not in existing]
    if not missing:
        return dict(existing)
    sources = {**existing, **(warm_from or {})}
    warm = {p.name: warm_guesses(p, sources, related_only=True) for p in missing}
    solved = solve_many(missing, options, pool=pool, progress=progress, warm=warm, siblings=existing.values())
    for sol in solved.values():
        sol.save(directory)
    return {**existing, **solved}


def _chain(problems, directory, solutions, solved_now, options, pool, progress) -> dict[str, Solution]:
    """The chain pass (`fallbacks.chain_many`) over the converged optima solved in this run, each saved.
    Problems loaded on a resume are left as they are, and so are unconverged ones: their failing polishes
    made the pass cost 29 minutes on 2 cores with them, and a resume retries them anyway."""
    targets = [p.name for p in problems if p.name in solved_now]
    chained = chain_many(solutions, targets, options, pool=pool, progress=progress)
    for sol in chained.values():
        sol.save(directory)
    return {**solutions, **chained}


def _release(directory, solutions, designs, options, pool, progress) -> dict[str, Solution]:
    """Each unconverged free problem solved again from its converged fixed-design optimum (and, with
    `options.release_siblings`, from its siblings' optima) with k and n_r set free
    (`fallbacks.release_many`), saved whether it converged or not (its record grows by the attempts)."""
    released = release_many(solutions, designs, options, pool=pool, progress=progress)
    for sol in released.values():
        sol.save(directory)
    return {**solutions, **released}


def _fixed_designs(out, problems, solutions, pub, options, pool, progress, *, force, retry_unconverged):
    """{free problem name: its problem solved with k and n_r held at the paper's values (`pub`)} for the
    published problems (saved in OUT/fixed, resumable as the free optima), warm-started from the free optima."""
    fixed_dir = out / "fixed"
    fixed_problems = {
        p.name: fixed_problem(p, pub[p.transmission][p.actuator][p.cost_fn]) for p in problems if p.transmission in pub
    }
    existing = (
        {} if force else _load_existing(fixed_dir, list(fixed_problems.values()), unconverged=not retry_unconverged)
    )
    existing = _with_feasible_designs(fixed_dir, existing, existing.values())
    by_name = _solve_missing(
        list(fixed_problems.values()),
        fixed_dir,
        existing,
        options,
        pool,
        progress,
        warm_from={f"free:{n}": s for n, s in solutions.items()},
    )
    return {free: by_name[fp.name] for free, fp in fixed_problems.items() if fp.name in by_name}


def _accurate(out, solutions, options, pool, progress, force, *, among=None):
    """(solutions, checks): every optimum re-integrated (`accuracy.check_all`, cached against its cost), the
    inaccurate ones refined (`accuracy.refine_inaccurate`); with `among` (names), only those may be refined."""
    checks = accuracy.check_all(out, solutions, pool=pool, progress=progress, force=force)
    todo = solutions if among is None else {n: solutions[n] for n in among}
    refined, checks = accuracy.refine_inaccurate(out, todo, checks, options, pool=pool, progress=progress)
    return {**solutions, **refined}, checks


def run(
    out: Path,
    *,
    options: SolverOptions | None = None,
    jobs: int = 1,
    force: bool = False,
    progress: Progress | None = None,
    problems: list[Problem] | None = None,
    retry_unconverged: bool = True,
    chain: bool = True,
) -> ReproduceResult:
    """Solve (or resume) everything and write the summary; see the module docstring.

    retry_unconverged: on resume, solve saved unconverged problems again (the default); False keeps them,
    each as the cheapest feasible design known (see `_with_feasible_designs`). chain: the chain pass over the
    optima solved in this run (`_chain`).

    All of it runs on one pool of `jobs` worker processes, so each worker builds its solvers once (about
    17 s per worker for the coarse and polish kinds). The accuracy refinement of the free optima (one long
    solve where an optimum misses the requirement: 118-264 s on one core) runs beside the fixed-design
    problems instead of after them: neither depends on the other, since both start from the chained free
    optima."""
    options = options or SolverOptions()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    problems = problems or all_problems()
    pub = published()

    with open_pool(jobs) as pool:
        existing = {} if force else _load_existing(out, problems, unconverged=not retry_unconverged)
        existing = _with_feasible_designs(out, existing, existing.values())
        solutions = _solve_missing(problems, out, existing, options, pool, progress)
        if chain:
            solutions = _chain(problems, out, solutions, set(solutions) - set(existing), options, pool, progress)

        fixed, (solutions, checks) = _beside(
            partial(
                _fixed_designs,
                out,
                problems,
                solutions,
                pub,
                options,
                pool,
                progress,
                force=force,
                retry_unconverged=retry_unconverged,
            ),
            partial(_accurate, out, solutions, options, pool, progress, force),
            parallel=pool is not None,
        )
        settled = solutions
        solutions = _release(out, solutions, [*fixed.values(), *solutions.values()], options, pool, progress)
        solutions = _with_feasible_designs(out, solutions, [*solutions.values(), *fixed.values()])
        changed = {n: s for n, s in solutions.items() if s is not settled[n]}
        if changed:  # released or replaced by a sibling's design: re-integrated (and refined) in turn
            solutions, checks = _accurate(out, solutions, options, pool, progress, False, among=changed)
        validation = _validations(out, solutions, pool, progress, force)
    rows = summary_rows(solutions, fixed, checks, pub)
    md = summary_markdown(rows, solutions, pub) + validation_markdown(solutions, validation)
    atomic_write_text(out / "summary.md", md)
    atomic_write_text(out / "summary.csv", to_csv(rows))
    return ReproduceResult(solutions, fixed, checks, rows, md)


def _beside(main, side, *, parallel: bool):
    """(main(), side()), with `side` run in a thread beside `main` where `parallel` (both only submit work to a
    process pool; without one they would share this process's solvers, so they run one after the other)."""
    if not parallel:
        second = side()
        return main(), second
    with cf.ThreadPoolExecutor(1) as thread:
        second = thread.submit(side)
        return main(), second.result()


def _validations(out: Path, solutions: dict[str, Solution], pool, progress, force: bool) -> dict[str, dict]:
    """One-hop MuJoCo replay of every optimum in both actuation forms (cached in validation.json)."""
    return accuracy.cached_map(
        out / "validation.json",
        out,
        solutions,
        _validate_one,
        "MuJoCo replay",
        pool=pool,
        progress=progress,
        force=force,
        computation=VALIDATION_COMPUTATION,
    )


VALIDATION_COMPUTATION = "replay.replay(hops=1, forms=callback+native, " + repr(ReplayOptions().sim) + ")"
"""What a cached MuJoCo validation was computed by (part of its fingerprint)."""


def _validate_one(path: str) -> dict:
    from mjhop.sim.replay import replay

    sol = load(path)
    out = {}
    for form in ("callback", "native"):
        summary = replay(sol, ReplayOptions(hops=1, form=form)).summary()
        summary.pop("hops")
        out[form] = summary
    return out
