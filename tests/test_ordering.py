"""Ordering: valid tours, independent length checks, reproducibility, aco vs greedy, brute force."""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from planning.contour import Contour
from planning.errors import OrderingError
from planning.ordering import METHODS, OrderingProblem, random_baseline, solve
from planning.ordering.aco_paper import pheromone_update
from planning.ordering.entry_rule import start_point

FAST = {
    "random": {},
    "aco-paper": {"ants": 8, "iterations": 10},
    "ga": {"population": 10, "generations": 10},
    "pso": {"particles": 10, "iterations": 10},
    "greedy": {},
    "aco": {"iterations": 30},
}


def circle(cx: float, cy: float, r: float, k: int = 16, phase: float = 0.0) -> np.ndarray:
    a = phase + np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def mixed_problem(n: int, seed: int, return_to_start: bool = True) -> OrderingProblem:
    rng = np.random.default_rng(seed)
    contours = []
    for _ in range(n):
        c = rng.uniform(0, 100, 2)
        pts = circle(c[0], c[1], rng.uniform(1, 4), int(rng.integers(5, 20)), rng.uniform(0, 6))
        closed = bool(rng.random() < 0.6)
        contours.append(Contour(pts if closed else pts[: len(pts) // 2 + 2], closed=closed))
    return OrderingProblem(contours, np.array([-5.0, -5.0]), return_to_start)


def plain_free_travel(problem: OrderingProblem, tour) -> float:
    """Independent recomputation: a plain loop over the legs."""
    pos = (float(problem.start[0]), float(problem.start[1]))
    total = 0.0
    for i, e, rev in zip(tour.order, tour.entries, tour.reversed):
        c = problem.contours[i]
        pts = c.points.tolist()
        if c.closed:
            entry = exit_ = pts[e]
        else:
            entry, exit_ = (pts[-1], pts[0]) if rev else (pts[0], pts[-1])
        total += math.dist(pos, entry)
        pos = exit_
    if problem.return_to_start:
        total += math.dist(pos, problem.start.tolist())
    return total


def plain_centroid_path(problem: OrderingProblem, order) -> float:
    pts = [problem.start.tolist()] + [problem.contours[i].points.mean(axis=0).tolist() for i in order]
    if problem.return_to_start:
        pts.append(problem.start.tolist())
    return sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("ret", [True, False])
def test_every_method_gives_a_valid_tour_with_the_length_it_reports(method: str, ret: bool) -> None:
    problem = mixed_problem(25, seed=3, return_to_start=ret)
    tour = solve(problem, method, seed=1, **FAST[method])
    assert sorted(tour.order.tolist()) == list(range(problem.n))
    for i, e, rev in zip(tour.order, tour.entries, tour.reversed):
        c = problem.contours[i]
        assert 0 <= e < c.n_points
        if c.closed:
            assert not rev
        else:
            assert e == (c.n_points - 1 if rev else 0)
    assert tour.free_travel_mm == pytest.approx(plain_free_travel(problem, tour), rel=1e-12)
    assert tour.centroid_path_mm == pytest.approx(plain_centroid_path(problem, tour.order), rel=1e-12)
    assert tour.history and 1 <= tour.iterations_to_converge <= len(tour.history)
    d = tour.to_dict(problem)
    assert d["order"] == tour.order.tolist() and len(d["entries"]) == problem.n


@pytest.mark.parametrize("method", list(METHODS))
def test_seeded_runs_repeat_exactly_and_one_contour_works(method: str) -> None:
    problem = mixed_problem(15, seed=4)
    a = solve(problem, method, seed=7, **FAST[method])
    b = solve(problem, method, seed=7, **FAST[method])
    assert a.order.tolist() == b.order.tolist() and a.entries.tolist() == b.entries.tolist()
    assert a.free_travel_mm == b.free_travel_mm and a.history == b.history
    one = OrderingProblem([Contour(circle(10, 0, 2))], np.zeros(2))
    t = solve(one, method, **FAST[method])
    assert t.order.tolist() == [0]
    if method in ("greedy", "aco", "random"):
        assert t.free_travel_mm == pytest.approx(2 * 8.0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_aco_is_never_longer_than_greedy(seed: int) -> None:
    problem = mixed_problem(40, seed=seed, return_to_start=seed % 2 == 0)
    greedy = solve(problem, "greedy")
    aco = solve(problem, "aco", seed=seed, iterations=20)
    assert aco.free_travel_mm <= greedy.free_travel_mm + 1e-9


def test_open_contours_are_reversed_when_that_is_shorter() -> None:
    # Two horizontal lines drawn left to right would need a long return; reversing the second
    # one (drawn right to left) makes a zig-zag with short legs.
    lines = [
        Contour(np.array([[0.0, 0.0], [100.0, 0.0]]), closed=False),
        Contour(np.array([[0.0, 5.0], [100.0, 5.0]]), closed=False),
    ]
    problem = OrderingProblem(lines, np.array([0.0, -1.0]), return_to_start=False)
    for method in ("greedy", "aco"):
        tour = solve(problem, method)
        assert tour.order.tolist() == [0, 1]
        assert tour.reversed.tolist() == [False, True]
        assert tour.free_travel_mm == pytest.approx(1.0 + 5.0)


def test_paper_start_rule_on_concentric_contours() -> None:
    # An outer circle; inner rings nested on the right only: the radial line towards +x crosses
    # the most inner contours, so the start is the outer point at angle 0.
    outer = Contour(circle(0, 0, 50, k=72))
    inner = [Contour(circle(20 + 6 * k, 0, 2, k=12)) for k in range(4)]
    problem = OrderingProblem([inner[0], outer, *inner[1:]], np.zeros(2))
    contour, entry = start_point(problem)
    assert contour == 1
    np.testing.assert_allclose(outer.points[entry], [50.0, 0.0], atol=1e-9)
    tour = solve(problem, "aco-paper", ants=4, iterations=3)
    assert tour.order[0] == 1 and tour.entries[0] == entry


def test_pheromone_update_against_hand_computation() -> None:
    tau = np.full((3, 3), 1.0)
    tours = np.array([[0, 1, 2], [0, 2, 1]])
    lengths = np.array([10.0, 20.0])
    new = pheromone_update(tau, tours, lengths, rho=0.5, q=2.0)
    # Both ants use every edge of the triangle (either direction): Delta = 2/10 + 2/20 = 0.3.
    expected = np.full((3, 3), 0.5 * 1.0 + 0.5 * 0.3)
    np.fill_diagonal(expected, 0.5)
    np.testing.assert_allclose(new, expected)
    # One ant on a 4-city tour: only its edges get Q/L.
    tau4 = np.zeros((4, 4))
    new4 = pheromone_update(tau4, np.array([[0, 2, 1, 3]]), np.array([4.0]), rho=1.0, q=1.0)
    on = {(0, 2), (2, 1), (1, 3), (3, 0)}
    for i, j in itertools.product(range(4), range(4)):
        assert new4[i, j] == pytest.approx(0.25 if (i, j) in on or (j, i) in on else 0.0)


def brute_force(problem: OrderingProblem) -> float:
    """Optimum over every order and every allowed entry state (tiny problems only)."""
    states = []
    for c in problem.contours:
        pts = c.points
        if c.closed:
            states.append([(tuple(p), tuple(p)) for p in pts])
        else:
            states.append([(tuple(pts[0]), tuple(pts[-1])), (tuple(pts[-1]), tuple(pts[0]))])
    s = tuple(problem.start)
    best = math.inf
    for order in itertools.permutations(range(problem.n)):
        # DP-free exhaustive: every combination of states along this order.
        for combo in itertools.product(*(states[i] for i in order)):
            pos, total = s, 0.0
            for entry, exit_ in combo:
                total += math.dist(pos, entry)
                pos = exit_
            if problem.return_to_start:
                total += math.dist(pos, s)
            best = min(best, total)
    return best


@pytest.mark.parametrize("seed", [0, 1])
def test_aco_finds_the_brute_force_optimum_on_a_tiny_problem(seed: int) -> None:
    rng = np.random.default_rng(seed)
    contours = []
    for k in range(6):
        c = rng.uniform(0, 60, 2)
        pts = circle(c[0], c[1], 3.0, k=3, phase=rng.uniform(0, 6))
        contours.append(Contour(pts, closed=True) if k % 3 else Contour(pts[:2], closed=False))
    problem = OrderingProblem(contours, np.array([0.0, 0.0]), return_to_start=seed == 0)
    optimum = brute_force(problem)
    tour = solve(problem, "aco", seed=0, iterations=40)
    assert tour.free_travel_mm == pytest.approx(optimum, rel=1e-9)


def test_random_baseline_is_the_mean_of_random_orders() -> None:
    problem = mixed_problem(12, seed=5)
    mean, std = random_baseline(problem, seed=3, shuffles=4)
    lengths = [solve(problem, "random", seed=3 + k).free_travel_mm for k in range(4)]
    assert mean == pytest.approx(np.mean(lengths)) and std == pytest.approx(np.std(lengths))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda p: solve(OrderingProblem([], np.zeros(2))), "no contours"),
        (lambda p: solve(OrderingProblem(p.contours, np.array([np.nan, 0.0]))), "start must be a finite"),
        (lambda p: solve(p, "tabu"), "unknown ordering method 'tabu'"),
        (lambda p: solve(p, "aco-paper", ants=0), "parameter ants must be an integer >= 1"),
        (lambda p: solve(p, "aco-paper", rho=1.5), "parameter rho must be a number in (0.0, 1.0]"),
        (lambda p: solve(p, "ga", elite=60), "elite (60) must be smaller than population (50)"),
        (lambda p: solve(p, "aco", time_budget_s=-1), "parameter time_budget_s"),
        (lambda p: solve(p, "pso", speed=3), "method 'pso' has no parameter speed; accepted: particles"),
        (lambda p: solve(p, "aco", seed=-1), "seed must be a non-negative integer"),
        (lambda p: random_baseline(p, shuffles=0), "parameter shuffles must be an integer >= 1"),
    ],
)
def test_errors_are_actionable(call, message: str) -> None:
    with pytest.raises(OrderingError) as err:
        call(mixed_problem(5, seed=0))
    assert message in str(err.value)


def _local_tour_length_matches(problem: OrderingProblem, lt) -> float:
    """The local tour's own length, checked against the reference objective of its reading."""
    from planning.ordering.local_search import read_tour
    from planning.ordering.problem import free_travel_length

    order, entries, rev = read_tour(problem, lt)
    length = free_travel_length(problem, order, entries, rev)
    assert lt.length() == pytest.approx(length, rel=1e-12)
    return length


@pytest.mark.parametrize("ret", [True, False])
def test_local_search_gain_is_exact_and_moves_entries(ret: bool) -> None:
    from planning.ordering.greedy import greedy_order
    from planning.ordering.local_search import build_local_tour, local_search, neighbour_lists

    problem = mixed_problem(60, seed=8, return_to_start=ret)
    order, entries, rev = greedy_order(problem)
    lt = build_local_tour(problem, order, entries, rev)
    before = _local_tour_length_matches(problem, lt)
    gain = local_search(lt, neighbour_lists(lt, 6))
    after = _local_tour_length_matches(problem, lt)
    assert gain > 0 and before - after == pytest.approx(gain, abs=1e-6)
    assert any(lt.entry[c] != e for c, e in zip(order, entries) if problem.contours[c].closed)


def test_closed_contours_are_reentered_at_their_best_points() -> None:
    from planning.ordering.local_search import build_local_tour, local_search, neighbour_lists

    # Start (0, 0) -> ring around (10, 0) -> ring around (10, 10) -> back, both rings entered at
    # their point of angle 0 (x + 2): re-choosing the entries alone reaches the optimum.
    rings = [Contour(circle(10, 0, 2, k=8), closed=True), Contour(circle(10, 10, 2, k=8), closed=True)]
    problem = OrderingProblem(rings, np.zeros(2))
    lt = build_local_tour(problem, np.array([0, 1]), np.array([0, 0]), np.zeros(2, dtype=bool))
    local_search(lt, neighbour_lists(lt, 2))
    assert lt.entry != [0, 0]
    assert _local_tour_length_matches(problem, lt) == pytest.approx(brute_force(problem), rel=1e-12)


def test_reinsertion_moves_a_contour_and_rechooses_its_entry_in_one_move() -> None:
    from planning.ordering.local_search import _reinsert, build_local_tour

    # Rings A (10, 0), B (20, 0), then X (10, 5), radius 3, entered at (13, 5). The best move is
    # X between A and B entered at its lowest point (10, 2): place and entry found together.
    rings = [Contour(circle(10, 0, 1, k=4)), Contour(circle(20, 0, 1, k=4)),
             Contour(circle(10, 5, 3, k=4))]
    problem = OrderingProblem(rings, np.zeros(2), return_to_start=False)
    lt = build_local_tour(problem, np.array([0, 1, 2]), np.array([2, 2, 0]), np.zeros(3, dtype=bool))
    before = lt.length()
    best = min(  # plain loops: X (point q) between consecutive stops u -> v of the tour without it
        math.dist(u, q) + math.dist(q, v) - math.dist(u, v)
        for u, v in [((0, 0), (9, 0)), ((9, 0), (19, 0))] for q in rings[2].points.tolist()
    )
    removed = math.dist((19, 0), (13, 5))
    gain, _ = _reinsert(lt, 2, [0, 1, 3], removed)
    assert gain == pytest.approx(removed - best) and lt.length() == pytest.approx(before - gain)
    assert lt.entry[2] == 3 and lt.t == [3, 0, 2, 1]
    _local_tour_length_matches(problem, lt)


@pytest.mark.parametrize("ant_every", [1, 2, 1000])
def test_colony_perturbations_keep_an_exact_length_and_improve(ant_every: int) -> None:
    # ant_every=1: ants only (ruin and recreate); 1000: kicks only; 2: the default alternation.
    from planning.ordering.aco import _candidate_states, _Colony
    from planning.ordering.greedy import greedy_order
    from planning.ordering.local_search import build_local_tour, local_search, neighbour_lists

    problem = mixed_problem(50, seed=11, return_to_start=ant_every != 2)
    lt = build_local_tour(problem, *greedy_order(problem))
    length = lt.length() - local_search(lt, neighbour_lists(lt, 6))
    colony = _Colony(problem, lt, length, _candidate_states(problem, 6), 6, ants=8, window=8,
                     ant_every=ant_every, alpha=1.0, beta=3.0, rho=0.1, tau_min=0.05,
                     rng=np.random.default_rng(0))
    improved = sum(colony.iterate() for _ in range(60))
    assert improved >= 1 and colony.length < length - 1e-6
    assert colony.length == pytest.approx(_local_tour_length_matches(problem, colony.lt), abs=1e-6)


def test_the_default_aco_repeats_exactly_with_its_default_parameters() -> None:
    """Plans must be reproducible on any machine: the default run depends on no clock."""
    problem = mixed_problem(60, seed=9)
    a, b = solve(problem, seed=5), solve(problem, seed=5)
    assert a.method == "aco"
    assert a.order.tolist() == b.order.tolist() and a.entries.tolist() == b.entries.tolist()
    assert a.reversed.tolist() == b.reversed.tolist() and a.history == b.history


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_neighbour_lists_against_brute_force(seed: int) -> None:
    """Each node's k nearest other nodes by the distance between their nearest ends, against a
    plain double loop over every pair of ends (a duplicated layout makes ties)."""
    from planning.ordering.greedy import greedy_order
    from planning.ordering.local_search import build_local_tour, neighbour_lists

    problem = mixed_problem(40, seed=seed)
    twins = OrderingProblem(problem.contours + problem.contours[:5], problem.start, True)
    order, entries, rev = greedy_order(twins)
    lt = build_local_tour(twins, order, entries, rev)
    ends = [e for e in range(2 * lt.size) if e != lt.phantom]
    for k in (1, 4, 9):
        near = neighbour_lists(lt, k)
        for a in range(lt.size):
            gap = {}
            for u in ends:
                for v in ends:
                    if u // 2 == a and v // 2 != a:
                        d = math.hypot(lt.x[u] - lt.x[v], lt.y[u] - lt.y[v])
                        gap[v // 2] = min(gap.get(v // 2, math.inf), d)
            want = sorted(gap.values())[:k]
            got = [gap[b] for b in near[a]]
            assert len(set(near[a])) == len(near[a]) == min(k, len(gap)), (a, near[a])
            assert got == pytest.approx(want, abs=1e-9), (a, k)


def test_entry_candidates_and_the_entry_dp_against_brute_force() -> None:
    """The spread candidates (plus the kept entry) of closed contours, both ends of open ones, and
    the DP's free travel against every combination of candidate entries on a tiny problem."""
    from planning.ordering.entry_dp import candidate_entries, optimal_entries
    from planning.ordering.problem import free_travel_length

    problem = mixed_problem(5, seed=4)
    for c in problem.contours:
        n = c.n_points
        for keep in (None, 0, n - 1, n // 3):
            got = candidate_entries(c, 4, keep)
            if not c.closed:
                assert got.tolist() == sorted({0, n - 1})
                continue
            spread = {int(i) for i in np.linspace(0, n, num=min(n, 4), endpoint=False).astype(int)}
            assert got.tolist() == sorted(spread | ({keep} if keep is not None else set()))
    order = np.arange(problem.n)
    cands = [candidate_entries(problem.contours[i], 4) for i in order]
    entries, rev, best = optimal_entries(problem, order, cands)
    assert free_travel_length(problem, order, entries, rev) == pytest.approx(best, abs=1e-9)
    brute = min(
        plain_free_travel(problem, SimpleNamespace(order=order, entries=combo, reversed=[
            not problem.contours[i].closed and e != 0 for i, e in zip(order, combo)]))
        for combo in itertools.product(*[c.tolist() for c in cands])
    )
    assert best == pytest.approx(brute, abs=1e-9)


def test_the_entry_memo_changes_no_tour(monkeypatch) -> None:
    """Closed contours of many points (the memo's case) among small ones and strokes, both
    returning and not: the colony with the memo of best entries gives exactly the tour it gives
    with the memo off (every contour below ENTRY_MEMO_POINTS)."""
    from planning.ordering import local_search

    real_memo_points = local_search.ENTRY_MEMO_POINTS
    rng = np.random.default_rng(5)
    contours = [Contour(circle(*rng.uniform(-80, 80, 2), rng.uniform(3, 20), k=int(rng.integers(150, 600)),
                               phase=rng.uniform(0, 6.3))) for _ in range(10)]
    contours += [Contour(circle(*rng.uniform(-80, 80, 2), 2.0)) for _ in range(10)]
    contours += [Contour(rng.uniform(-80, 80, (2, 2)), closed=False) for _ in range(5)]
    assert sum(c.n_points >= local_search.ENTRY_MEMO_POINTS for c in contours) == 10
    real_legs = local_search._legs
    passes = []  # point passes of the entry moves and re-insertions

    def counted(*args):
        passes[-1] += 1
        return real_legs(*args)

    monkeypatch.setattr(local_search, "_legs", counted)
    for ret in (True, False):
        problem = OrderingProblem(contours, np.zeros(2), ret)
        passes.append(0)
        with_memo = solve(problem, "aco", seed=3)
        monkeypatch.setattr(local_search, "ENTRY_MEMO_POINTS", 10**9)
        passes.append(0)
        without = solve(problem, "aco", seed=3)
        monkeypatch.setattr(local_search, "ENTRY_MEMO_POINTS", real_memo_points)
        for name in ("order", "entries", "reversed"):
            np.testing.assert_array_equal(getattr(with_memo, name), getattr(without, name))
        assert with_memo.free_travel_mm == without.free_travel_mm
        assert passes[-2] < 0.8 * passes[-1]  # the memo answered many of them
