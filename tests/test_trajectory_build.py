"""build_trajectory end to end: reachability first, slow-downs per contour, output format, and
the real paper arm."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from planning.contour import Contour
from planning.errors import UnreachableError
from planning.kinematics import Kinematics, load_robot
from planning.trajectory import TrajectoryParams, build_trajectory
from planning.trajectory.drawing import ContourDrawer
from planning.validation import validate
from test_trajectory_support import GantryKinematics, flat_plane, in_order

DT = 0.008


def circle(cx: float, cy: float, r: float, n: int = 200) -> Contour:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return Contour(np.column_stack([cx + r * np.cos(th), cy + r * np.sin(th)]))


def star(cx: float, cy: float, r: float) -> Contour:
    """Five sharp points: needs slowing down at the tips."""
    th = np.linspace(0, 2 * np.pi, 10, endpoint=False)
    rad = np.where(np.arange(10) % 2 == 0, r, 0.4 * r)
    return Contour(np.column_stack([cx + rad * np.cos(th), cy + rad * np.sin(th)]))


@pytest.fixture(scope="module")
def gantry_job():
    kin = GantryKinematics(v=2.0, a=20.0, j=400.0)
    plane = flat_plane()
    contours = [circle(-20, 0, 12), star(25, 5, 8), circle(0, 30, 6)]
    # tangential limits the gantry's joints can follow, so that a circle's start and stop are
    # not what slows it (its speed factor compares with the law at these limits)
    params = TrajectoryParams(draw_accel_mm_s2=500.0, draw_jerk_mm_s3=5000.0)
    traj = build_trajectory(contours, in_order(3), kin, plane, params, kin.model.home_q)
    return kin, plane, contours, params, traj


def test_layout_labels_and_csv(gantry_job, tmp_path) -> None:
    kin, plane, contours, params, traj = gantry_job
    np.testing.assert_allclose(np.diff(traj.t), DT, atol=1e-12)
    np.testing.assert_allclose(traj.q[0], kin.model.home_q)
    np.testing.assert_allclose(traj.q[-1], kin.model.home_q, atol=1e-9)
    kinds = [s.label for s in traj.segments]
    assert kinds == ["approach", "draw:0", "transit", "draw:1", "transit", "draw:2", "return"]
    for prev, seg in zip(traj.segments, traj.segments[1:]):
        assert seg.start == prev.end + 1 and seg.t_start_s == pytest.approx(prev.t_end_s)
    assert set(traj.segment) == set(kinds)
    assert traj.cycle_time_s == pytest.approx(traj.draw_time_s + traj.transit_time_s)
    path = tmp_path / "trajectory.csv"
    traj.to_csv(path)
    rows = list(csv.reader(path.open()))
    assert rows[0] == ["t", "q1", "q2", "q3", "q4", "q5", "q6", "segment"]
    assert len(rows) == traj.t.size + 1 and rows[1][-1] == "approach" and rows[-1][-1] == "return"
    np.testing.assert_allclose(np.array([r[1:7] for r in rows[1:]], float), traj.q, rtol=0, atol=0)


def test_good_job_validates(gantry_job) -> None:
    kin, plane, contours, params, traj = gantry_job
    rep = validate(traj, kin, kin.model.limits, contours, in_order(3), plane, params)
    assert rep.passed, rep.failures[:5]
    assert rep.max_deviation_mm < 0.1
    assert max(max(v) for v in rep.limit_usage.values()) <= 1.0


def test_only_the_over_fast_contour_is_slowed(gantry_job) -> None:
    kin, plane, contours, params, traj = gantry_job
    by_contour = {s.contour: s for s in traj.segments if s.kind == "draw"}
    assert by_contour[0].speed_factor > 0.9 and by_contour[2].speed_factor > 0.9  # circles fit
    assert by_contour[1].speed_factor < 0.7  # the star's tips do not
    # the circles are drawn exactly as in a job without the star: the slow-down stays local
    alone = build_trajectory([contours[0], contours[2]], in_order(2), kin, plane, params, kin.model.home_q)
    for seg, ref in zip([by_contour[0], by_contour[2]], [s for s in alone.segments if s.kind == "draw"]):
        assert seg.duration_s == pytest.approx(ref.duration_s)
        np.testing.assert_allclose(traj.q[seg.start: seg.end + 1], alone.q[ref.start: ref.end + 1], atol=1e-12)


def test_unreachable_point_is_named_before_any_heavy_work(monkeypatch) -> None:
    kin = GantryKinematics(q_span=1.0)  # +-100 mm reach
    far = circle(95, 0, 10)  # crosses x = 100 mm
    def boom(*a, **k):
        raise AssertionError("drawing was prepared before the reachability check")
    monkeypatch.setattr(ContourDrawer, "prepare", boom)
    with pytest.raises(UnreachableError) as err:
        build_trajectory([circle(0, 0, 5), far], in_order(2), kin, flat_plane(), TrajectoryParams(), kin.model.home_q)
    assert "contour 1 point" in str(err.value) and err.value.position_mm[0] > 100.0


def test_paper_arm_small_job_validates() -> None:
    model = load_robot("paper-arm")
    kin = Kinematics(model)
    plane = model.default_work_plane
    contours = [circle(-30, 10, 10), circle(25, -15, 6)]
    params = TrajectoryParams()
    traj = build_trajectory(contours, in_order(2), kin, plane, params, model.home_q)
    rep = validate(traj, kin, model.limits, contours, in_order(2), plane, params)
    assert rep.passed, rep.failures[:5]
    assert rep.max_deviation_mm < 0.1
    # one configuration throughout: no joint jumps between samples
    assert np.abs(np.diff(traj.q, axis=0)).max() < 0.05


def test_sample_logo_on_the_paper_arm_validates() -> None:
    from pathlib import Path

    from planning.contours import contours_from_picture
    from planning.ordering import OrderingProblem, solve
    from planning.placement import Placement

    logo = Path(__file__).resolve().parents[1] / "config" / "samples" / "logo.png"
    contours, _ = contours_from_picture(logo, Placement(width_mm=200))
    model = load_robot("paper-arm")
    kin = Kinematics(model)
    plane = model.default_work_plane
    start = plane.to_plane(kin.fk(model.home_q[None])[:, :3, 3])[0, :2]
    tour = solve(OrderingProblem(contours, start, True), "greedy", seed=0)
    params = TrajectoryParams()
    traj = build_trajectory(contours, tour, kin, plane, params, model.home_q)
    rep = validate(traj, kin, model.limits, contours, tour, plane, params)
    assert rep.passed, rep.failure_counts
    assert rep.max_deviation_mm < 0.1
    assert len([s for s in traj.segments if s.kind == "draw"]) == len(contours)


def test_raw_samples_crowd_into_corners_so_the_joint_path_follows_the_spline() -> None:
    """A star's tips are blends a fraction of a millimetre long: the raw IK samples must crowd
    into them (not just every ik_spacing_mm), and FK of the joint path must then stay on the
    Cartesian spline everywhere (here within 0.01 mm of the nearest spline point)."""
    from scipy.spatial import cKDTree

    from planning.trajectory.drawing import raw_arc_lengths

    model = load_robot("paper-arm")
    kin = Kinematics(model)
    plane = model.default_work_plane
    params = TrajectoryParams()
    drawer = ContourDrawer(kin, plane, model.limits, params)
    tip = star(0, 0, 15)
    pts = tip.drawn_from(0, False)
    prepared = drawer.prepare(pts, True, model.home_q)
    s_raw = raw_arc_lengths(prepared.path, params.ik_spacing_mm)
    assert np.array_equal(s_raw, prepared.s_raw)
    assert s_raw[0] == 0.0 and s_raw[-1] == prepared.path.length_mm and np.all(np.diff(s_raw) > 0)
    steps = np.diff(s_raw)
    assert steps.max() <= params.ik_spacing_mm + 1e-9
    assert steps.min() < params.ik_spacing_mm / 4  # crowded somewhere: in the tips' blends
    s = np.linspace(0.0, prepared.path.length_mm, 20000)
    tool = plane.to_plane(kin.fk(prepared.joint_path(s))[:, :3, 3])[:, :2]
    dense = prepared.path.position(np.linspace(0.0, prepared.path.length_mm, 200000))
    assert cKDTree(dense).query(tool)[0].max() < 0.01


def test_two_workers_draw_the_same_plan_as_one() -> None:
    """The second half of the tour drawn in a forked process (seeded by the chained exit IK) is
    sample for sample the plan drawn in one process; with another thread running it does not
    fork at all (and is still the same)."""
    import threading

    from planning.forked import second_core
    from planning.trajectory import contour_batch

    model = load_robot("paper-arm")
    kin = Kinematics(model)
    plane = model.default_work_plane
    contours = [circle(-30 + 15 * k, 10 - 8 * (k % 3), 5 + k % 4, n=400) for k in range(6)] + [star(30, -20, 9)]
    tour = in_order(len(contours))
    one = build_trajectory(contours, tour, kin, plane, TrajectoryParams(workers=1), model.home_q)
    drawn = [c.drawn_from(0, False) for c in contours]
    assert second_core() and contour_batch.work_mm(drawn).sum() >= contour_batch.MIN_WORK_TO_SPLIT_MM
    two = build_trajectory(contours, tour, kin, plane, TrajectoryParams(workers=2), model.home_q)
    np.testing.assert_array_equal(one.q, two.q)
    assert [s.speed_factor for s in one.segments] == [s.speed_factor for s in two.segments]
    assert one.smoothness == two.smoothness
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert not second_core()
        threaded = build_trajectory(contours, tour, kin, plane, TrajectoryParams(workers=2), model.home_q)
    finally:
        stop.set()
        other.join()
    np.testing.assert_array_equal(one.q, threaded.q)


def test_the_tour_is_cut_where_the_two_halves_have_about_equal_work() -> None:
    """One long straight stroke (2 points) then many small rings: the cut is by work (a fixed
    share per contour plus its length), where points would put almost half the rings with the
    stroke; it is the most even cut (brute force), within one contour's work."""
    from planning.trajectory import contour_batch

    def best_cut(w: list[float], chain: float = 0.0) -> int:
        return min(range(1, len(w)), key=lambda k: abs(sum(w[:k]) - chain * k - sum(w[k:])))

    stroke = np.array([[0.0, 0.0], [600.0, 0.0]])
    ring = circle(0.0, 0.0, 0.5, n=8).drawn_from(0, False)  # closed: ends on its entry
    drawn = [stroke] + [ring] * 40
    work = contour_batch.work_mm(drawn)
    ring_mm = float(np.linalg.norm(np.diff(ring, axis=0), axis=1).sum())
    np.testing.assert_allclose(work, [contour_batch.CONTOUR_WORK_MM + 600.0] + [contour_batch.CONTOUR_WORK_MM + ring_mm] * 40)
    cut = contour_batch.split_index(work)
    assert cut == best_cut(list(work)) and abs(work[:cut].sum() - work[cut:].sum()) <= work.max()
    by_points = best_cut([float(len(p)) for p in drawn])
    assert cut < 15 < by_points  # the stroke's 600 mm weigh as much as ~20 rings; its 2 points as none
    for w in ([1.0, 1.0], [5.0, 1.0, 1.0, 1.0], [1.0] * 7, list(np.random.default_rng(3).uniform(1, 50, 99))):
        k = contour_batch.split_index(w)
        assert k == best_cut(w) and abs(sum(w[:k]) - sum(w[k:])) <= max(w)
        # the forked half also chains the seed through the first half (chain x k, below any
        # contour's work): a cut no earlier
        k_chain = contour_batch.split_index(w, 0.5)
        assert k_chain == best_cut(w, 0.5) >= k


def test_an_error_in_the_forked_half_reaches_the_caller_as_itself(monkeypatch) -> None:
    """A contour of the second half that fails (here: made to fail, in both processes) fails
    the plan with the same error (type, code, text) as in one process, and a real
    UnreachableError survives the trip between processes with its index and position."""
    import pickle

    model = load_robot("paper-arm")
    contours = [circle(-30 + 15 * k, 10 - 8 * (k % 3), 5 + k % 4, n=400) for k in range(7)]
    errors = [(type(e), e.code, str(e)) for e in errors_when_contours_fail(monkeypatch, contours, model, {"contour 6"})]
    assert errors[0] == errors[1]
    lost = pickle.loads(pickle.dumps(UnreachableError(7, np.array([1.0, 2.0, 3.0]), "no IK")))
    assert (type(lost), lost.index, lost.position_mm, str(lost)) == (
        UnreachableError, 7, [1.0, 2.0, 3.0], str(UnreachableError(7, [1.0, 2.0, 3.0], "no IK")))


def errors_when_contours_fail(monkeypatch, contours: list[Contour], model, labels: set[str]) -> list[Exception]:
    """The errors of planning ``contours`` in order on ``model``'s default plane on one process
    and on two, with the contours named ``labels`` made to fail their fit (in both processes)."""
    from planning.errors import TrajectoryError
    from planning.trajectory import contour_batch

    real_draw_one = contour_batch.draw_one

    def failing_draw_one(planners, points, closed, q_from, xy_from, label):
        if label in labels:
            raise TrajectoryError(f"{label} still exceeds the joint limits")
        return real_draw_one(planners, points, closed, q_from, xy_from, label)

    monkeypatch.setattr(contour_batch, "draw_one", failing_draw_one)
    errors = []
    for workers in (1, 2):
        with pytest.raises(TrajectoryError) as caught:
            build_trajectory(contours, in_order(len(contours)), Kinematics(model), model.default_work_plane,
                             TrajectoryParams(workers=workers), model.home_q)
        errors.append(caught.value)
    return errors


def test_forked_worker_returns_raises_dies_and_is_reaped() -> None:
    """The fork helper's contract: the value comes back; a planning error comes back as itself;
    a child that dies without a result is an error, not a hang; an abandoned child is killed
    and reaped (no zombie left)."""
    import os
    import time

    from planning.errors import TrajectoryError
    from planning.forked import Forked, ForkedWorkerError

    assert Forked(sum, [1, 2, 3]).result() == 6

    def fails() -> None:
        raise TrajectoryError("contour 3 still exceeds the joint limits")

    with pytest.raises(TrajectoryError, match="contour 3 still exceeds"):
        Forked(fails).result()
    with pytest.raises(ForkedWorkerError):
        Forked(os._exit, 3).result()
    sleeper = Forked(time.sleep, 60)  # the victim, not a wait: a worker that would run for a minute
    t0 = time.monotonic()
    sleeper.abandon()
    assert time.monotonic() - t0 < 5
    with pytest.raises(ChildProcessError):
        os.waitpid(sleeper.pid, os.WNOHANG)


def test_a_second_half_seeded_off_the_first_halfs_end_is_drawn_again(monkeypatch) -> None:
    """If the IK chain's seed for the second half is not the state the first half really ends
    in (here: forced off by a full turn of joint 6), the second half is redrawn from the real
    one: the plan is still the single-process plan."""
    from planning.trajectory import contour_batch

    model = load_robot("paper-arm")
    kin = Kinematics(model)
    plane = model.default_work_plane
    contours = [circle(-30 + 15 * k, 10 - 8 * (k % 3), 5 + k % 4, n=400) for k in range(6)]
    one = build_trajectory(contours, in_order(6), kin, plane, TrajectoryParams(workers=1), model.home_q)
    real_states = contour_batch.exit_states

    def states_off_by_a_turn(*args):
        return [q + np.r_[0, 0, 0, 0, 0, 2 * np.pi] for q in real_states(*args)]

    monkeypatch.setattr(contour_batch, "exit_states", states_off_by_a_turn)
    two = build_trajectory(contours, in_order(6), kin, plane, TrajectoryParams(workers=2), model.home_q)
    np.testing.assert_array_equal(one.q, two.q)


@pytest.mark.parametrize("cut", ["first", "last"])
def test_a_process_that_runs_out_takes_over_the_others_contours(monkeypatch, caplog, cut: str) -> None:
    """The cut forced to one end (the first contour alone in one half, or the last): the process
    with one contour takes over the later part of the other's unclaimed contours, again and again
    as it runs out, and the plan is still sample for sample the single-process plan; a contour made
    to fail among them fails the plan with the single-process error (the first in tour order)."""
    import logging
    import re

    from planning.trajectory import contour_batch

    model = load_robot("paper-arm")
    kin = Kinematics(model)
    plane = model.default_work_plane
    contours = [circle(-40 + 12 * k, 12 - 8 * (k % 3), 3 + k % 4, n=300) for k in range(8)]
    one = build_trajectory(contours, in_order(8), kin, plane, TrajectoryParams(workers=1), model.home_q)
    monkeypatch.setattr(contour_batch, "split_index", lambda work, chain_mm=0.0: 1 if cut == "first" else len(work) - 1)
    with caplog.at_level(logging.DEBUG, logger=contour_batch.__name__):
        two = build_trajectory(contours, in_order(8), kin, plane, TrajectoryParams(workers=2), model.home_q)
    np.testing.assert_array_equal(one.q, two.q)
    assert [s.speed_factor for s in one.segments] == [s.speed_factor for s in two.segments]
    counts = [re.search(r"drew (\d+) \+ (\d+) contours .*; (\d+) \+ (\d+) take-overs", r.getMessage())
              for r in caplog.records]
    mine, theirs, my_takes, their_takes = (int(g) for g in next(m for m in counts if m).groups())
    assert mine + theirs == 8
    # the process left with one contour did take over (and the other drew less than all the rest)
    assert (my_takes if cut == "first" else their_takes) >= 1
    assert (theirs if cut == "first" else mine) < 7

    errors = [str(e) for e in errors_when_contours_fail(monkeypatch, contours, model, {"contour 4", "contour 6"})]
    assert errors[0] == errors[1] and "contour 4" in errors[0]


@pytest.mark.parametrize("robot", ["jaka-zu7", "paper-arm"])
def test_the_exit_chain_finds_the_very_state_each_contour_is_left_in(robot: str) -> None:
    """Drawn in one process, the start of a page of text (a corpus picture whose path IK and
    single-pose IK round differently at some contours' ends) is left, contour after contour, in
    exactly the joint states the single-pose chain from home finds, so a forked or taken-over
    share seeded by the chain is not drawn again; a path end that is not that state (off by
    1e-6 rad) is kept as it is."""
    from bench.corpus_pictures import picture_bytes
    from planning.contours import contours_from_picture
    from planning.ordering import OrderingProblem, solve
    from planning.placement import Placement
    from planning.trajectory import contour_batch
    from planning.trajectory.assemble import drawn_contours
    from planning.trajectory.transitions import TransitPlanner
    from planning.pipeline import home_point_on_plane

    model = load_robot(robot)
    kin = Kinematics(model)
    plane = model.default_work_plane
    contours, _ = contours_from_picture(picture_bytes("text_simplex"), Placement(width_mm=150.0))
    contours = contours[:60]
    tour = solve(OrderingProblem(contours, home_point_on_plane(kin, model.home_q, plane), True), "greedy")
    drawn = drawn_contours(contours, tour)
    params = TrajectoryParams(workers=1)
    planners = contour_batch.JobPlanners(ContourDrawer(kin, plane, model.limits, params),
                                         TransitPlanner(kin, plane, model.limits, params))
    ids = [int(i) for i in tour.order]
    out = contour_batch.draw_run(planners, drawn, [contours[i].closed for i in ids], ids, model.home_q, None)
    chain = contour_batch.exit_states(planners.drawer, drawn, model.home_q, [str(i) for i in ids])
    for drawing, state in zip(out, chain):
        np.testing.assert_array_equal(drawing.q_exit, state)
    off = out[0].q_exit + 1e-6
    np.testing.assert_array_equal(contour_batch.exit_state(planners.drawer, drawn[0], model.home_q, off, "contour 0"), off)


def test_an_unreachable_point_fails_a_forked_plan_as_it_fails_one_process() -> None:
    """A job big enough to be drawn on two processes, with one contour crossing the reach: the
    reachability check (run on the forked process while this one starts drawing) fails it with
    the same error, naming the same point, as in one process."""
    from planning.trajectory import contour_batch

    kin = GantryKinematics(q_span=1.0)  # +-100 mm reach
    contours = [circle(-60 + 20 * k, 0, 8) for k in range(6)] + [circle(95, 40, 10)]
    drawn = [c.drawn_from(0, False) for c in contours]
    assert contour_batch.work_mm(drawn).sum() >= contour_batch.MIN_WORK_TO_SPLIT_MM
    errors = []
    for workers in (1, 2):
        with pytest.raises(UnreachableError) as err:
            build_trajectory(contours, in_order(7), kin, flat_plane(), TrajectoryParams(workers=workers), kin.model.home_q)
        errors.append((str(err.value), err.value.index, list(err.value.position_mm)))
    assert errors[0] == errors[1] and "contour 6 point" in errors[0][0]


@pytest.mark.parametrize("when", ["drawing", "before its check"])
def test_a_forked_worker_that_dies_only_moves_its_work_here(monkeypatch, caplog, when: str) -> None:
    """The forked worker killed (``os._exit``, as the kernel's OOM killer would) at its first
    contour, or before it has run the job's reachability check: this process draws its contours
    (the plan is sample for sample the single-process plan), and runs the check itself (an
    unreachable point fails the job with the single-process error), instead of failing the job."""
    import logging
    import os

    from planning.trajectory import assemble, contour_batch

    parent = os.getpid()
    model = load_robot("paper-arm")
    kin = Kinematics(model)
    plane = model.default_work_plane
    contours = [circle(-30 + 15 * k, 10 - 8 * (k % 3), 5 + k % 4, n=300) for k in range(6)]
    if when == "before its check":
        contours.append(circle(5000.0, 0.0, 5.0))  # far out of reach
    one_error = None
    try:
        one = build_trajectory(contours, in_order(len(contours)), kin, plane, TrajectoryParams(workers=1), model.home_q)
    except UnreachableError as exc:
        one_error = str(exc)
    assert (one_error is None) == (when == "drawing")

    def dies_in_the_child(real):
        def wrapped(*args, **kwargs):
            if os.getpid() != parent:
                os._exit(9)
            return real(*args, **kwargs)
        return wrapped

    if when == "drawing":
        monkeypatch.setattr(contour_batch, "draw_one", dies_in_the_child(contour_batch.draw_one))
    else:
        monkeypatch.setattr(assemble, "check_reachable", dies_in_the_child(assemble.check_reachable))
    with caplog.at_level(logging.WARNING, logger=contour_batch.__name__):
        if one_error is None:
            two = build_trajectory(contours, in_order(6), kin, plane, TrajectoryParams(workers=2), model.home_q)
            np.testing.assert_array_equal(one.q, two.q)
        else:
            with pytest.raises(UnreachableError) as err:
                build_trajectory(contours, in_order(7), kin, plane, TrajectoryParams(workers=2), model.home_q)
            assert str(err.value) == one_error
    assert any("forked contour worker lost" in r.getMessage() for r in caplog.records)
