"""Feeding plans with exact and capturing pivots (planner.feeding).

The capturing cells here are :func:`tests.capture_fixtures.from_exact` (the exact
grasps, q = f) with ``lower=`` overrides that fake the cells only capturing makes
feasible: the feeding plans depend on the cells' frictions only, not on how the
capturing planner finds them.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner import GripperOptions, load_part, make_part, transition_matrix
from planner.feeding import FeedingPlan, feedability, feeding_plan, shortest_paths
from planner.types import UserError
from tests import generated
from tests.capture_fixtures import from_exact

ROOT = Path(__file__).resolve().parents[2]
COUNTER = ROOT / "tests" / "data" / "parts" / "counter.unitsmm.STL"


# --------------------------------------------------------------------------- the reference

def reference_paths(exact, capturing):
    """Brute force: every simple path i -> j, every choice of kind per step.

    A walk that repeats a pose is never better than the path that skips the
    loop (fewer grasps, no more friction, no more capturing steps), so simple
    paths suffice. Returns ``{(i, j): (grasps, friction, capturing steps)}``, the
    lexicographic least, for the pairs with a plan.
    """
    m = len(exact)
    out = {}
    for i, j in itertools.product(range(m), repeat=2):
        if i == j:
            out[(i, j)] = (0, 0.0, 0)
            continue
        best = None
        others = [k for k in range(m) if k not in (i, j)]
        for n_mid in range(len(others) + 1):
            for mid in itertools.permutations(others, n_mid):
                nodes = (i, *mid, j)
                for kinds in itertools.product((0, 1), repeat=len(nodes) - 1):
                    costs = [(exact, capturing)[k][u, v] for k, u, v in
                             zip(kinds, nodes, nodes[1:])]
                    if not all(np.isfinite(costs)):
                        continue
                    key = (len(nodes) - 1, max(costs), sum(kinds))
                    best = key if best is None or key < best else best
        if best is not None:
            out[(i, j)] = best
    return out


def _random_costs(rng, m, *, below_exact: bool):
    """Frictions from a few values (many ties), inf for no grasp; the diagonal nan."""
    levels = np.array([0.0, 0.1, 0.2, 0.3, 0.5, np.inf, np.inf])
    exact = rng.choice(levels, size=(m, m))
    capturing = rng.choice(levels, size=(m, m))
    if below_exact:  # as the contract says: a capturing cell never needs more
        capturing = np.minimum(capturing, exact)
    for a in (exact, capturing):
        np.fill_diagonal(a, np.nan)
    return exact, capturing


def _check_steps(paths, exact, capturing, i, j, expect):
    steps = paths.steps(i, j)
    grasps, mu, n_cap = expect
    assert len(steps) == grasps == paths.length[i, j]
    nodes = [i] + [v for _, v, _ in steps]
    assert nodes[-1] == j and [u for u, _, _ in steps] == nodes[:-1]
    costs = [capturing[u, v] if captured else exact[u, v] for u, v, captured in steps]
    assert all(np.isfinite(costs))
    assert max(costs, default=0.0) == mu == paths.mu[i, j]
    assert sum(c for _, _, c in steps) == n_cap == paths.n_capturing[i, j]
    # A capturing step where the exact one would do at the plan's friction is never taken.
    assert all(exact[u, v] > mu for u, v, captured in steps if captured)


@pytest.mark.parametrize("seed", range(40))
def test_shortest_paths_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 7))
    exact, capturing = _random_costs(rng, m, below_exact=seed % 2 == 0)
    paths = shortest_paths(exact, capturing)
    expect = reference_paths(exact, capturing)
    for i, j in itertools.product(range(m), repeat=2):
        if (i, j) not in expect:
            assert paths.length[i, j] == -1 and paths.steps(i, j) is None
            assert paths.mu[i, j] == math.inf
            continue
        _check_steps(paths, exact, capturing, i, j, expect[(i, j)])
    # Exact pivots alone: the reference with no capturing step possible.
    alone = shortest_paths(exact)
    none = np.full_like(capturing, np.inf)
    expect = reference_paths(exact, none)
    for (i, j), (grasps, mu, _) in expect.items():
        assert alone.length[i, j] == grasps and alone.mu[i, j] == mu
        assert alone.n_capturing[i, j] == 0
    assert (alone.length >= 0).sum() == len(expect)


def test_fewest_capturing_steps_beats_the_least_friction_prefix():
    """0 -> 3 is cheaper through a capturing step (0 -> 1 -> 3 needs 0.1 so far) than
    all exact (0 -> 2 -> 3 needs 0.3), but the last step 3 -> 4 needs 0.5 either way:
    the plan is the all-exact one. One label per pose would keep only the first."""
    inf = np.inf
    exact = np.full((5, 5), inf)
    capturing = np.full((5, 5), inf)
    capturing[0, 1] = 0.1
    exact[0, 2] = 0.3
    exact[1, 3] = exact[2, 3] = 0.0
    exact[3, 4] = 0.5
    paths = shortest_paths(exact, capturing)
    assert paths.steps(0, 4) == ((0, 2, False), (2, 3, False), (3, 4, False))
    assert paths.mu[0, 4] == 0.5 and paths.n_capturing[0, 4] == 0
    # Stopping at 3, the capturing prefix needs less friction: friction before kind.
    assert paths.steps(0, 3) == ((0, 1, True), (1, 3, False))
    assert paths.mu[0, 3] == 0.1


def test_exact_wins_a_tie_with_capturing_and_lower_ids_win_the_rest():
    exact = np.array([[np.nan, 0.2, 0.2, np.inf],
                      [np.inf, np.nan, np.inf, 0.1],
                      [np.inf, np.inf, np.nan, 0.1],
                      [np.inf, np.inf, np.inf, np.nan]])
    capturing = exact.copy()  # every capturing cell ties its exact one
    capturing[1, 3] = 0.2  # needs more than exact, less than the plan's friction
    paths = shortest_paths(exact, capturing)
    # 0 -> 3: two grasps through 1 or 2 at 0.2; exact at equal friction, then pose 1.
    assert paths.steps(0, 3) == ((0, 1, False), (1, 3, False))
    capturing[0, 3] = 0.4  # one capturing grasp beats two exact ones: fewest grasps first
    assert shortest_paths(exact, capturing).steps(0, 3) == ((0, 3, True),)


# --------------------------------------------------------------------------- real parts

def _box(extents=(1.0, 2.0, 3.0), rng=None):
    mesh = trimesh.creation.box(extents)
    arrays = (np.asarray(mesh.vertices) + (4.0, -2.0, 1.0), np.asarray(mesh.faces))
    if rng is not None:  # subdivided, rotated, far from the origin, float32 noise
        arrays = trimesh.remesh.subdivide(*arrays)
        arrays = generated.rotated(arrays, rng, shift=200.0)
        arrays = generated.float32_noise(arrays, rng)
    return make_part(*arrays[:2], source="box")


def _anti(matrix, pose):
    (other,) = [p for p in matrix.poses if np.dot(p.normal, pose.normal) < -1 + 1e-6]
    return other


@pytest.fixture(scope="module", params=["clean", "rotated"])
def box_matrix(request):
    rng = None if request.param == "clean" else np.random.default_rng(5)
    return transition_matrix(_box(rng=rng))


def test_box_capturing_inversion_shortens_a_plan(box_matrix):
    """A 1x2x3 box: every exact cell but the inversions needs no friction (up to noise),
    an inversion takes two grasps; one faked capturing inversion at 0.2 takes one."""
    matrix = box_matrix
    assert matrix.n_poses == 6
    # The inversion with no exact grasp (float32 noise tilts opposite faces by ~1e-6
    # rad: the noisy box's inversions get exact cells, one of them at mu ~0.55).
    a = max(matrix.poses, key=lambda p: matrix.min_mu[matrix.index_of[p.id],
                                                      matrix.index_of[_anti(matrix, p).id]])
    b = _anti(matrix, a)
    assert matrix.min_mu[matrix.index_of[a.id], matrix.index_of[b.id]] > 0.5
    capturing = from_exact(matrix, lower={(a.id, b.id): 0.2})
    plan = feeding_plan(matrix, capturing, 0.3, target=b.id)
    start = plan.start(a.id)
    assert start.grasps == 1 and start.steps[0].kind == "capturing"
    assert start.steps[0].mu == 0.2 and start.mu == 0.2
    # Every other start: one exact grasp at no friction (the box's faces are square).
    for s in plan.starts:
        if s.pose.id not in (a.id, b.id):
            assert s.grasps == 1 and s.steps[0].kind == "exact" and s.mu < 1e-5
    assert plan.start(b.id).steps == () and plan.start(b.id).mu == 0.0
    assert plan.capturing and plan.n_capturing == 1 and plan.worst_mu == 0.2
    p = {s.pose.id: s.pose.probability for s in plan.starts}
    assert plan.share_fed == pytest.approx(1.0) and plan.share_unfed == pytest.approx(0.0)
    assert plan.expected_grasps == pytest.approx(1.0 - p[b.id])
    # Below the capturing cell's friction, the inversion takes two exact grasps again.
    low = feeding_plan(matrix, capturing, 0.1, target=b.id)
    assert low.start(a.id).grasps == 2
    assert all(st.kind == "exact" for st in low.start(a.id).steps)
    assert low.expected_grasps == pytest.approx(1.0 - p[b.id] + p[a.id])
    # Exact pivots only: the same as the matrix's own plans.
    exact = feeding_plan(matrix, None, 0.3, target=b.id)
    assert not exact.capturing and exact.start(a.id).grasps == 2
    assert [st.target for st in exact.start(a.id).steps] == \
        list(matrix.plan(a.id, b.id, 0.3).poses[1:])


def test_capturing_equal_to_exact_changes_nothing(box_matrix):
    """from_exact without overrides: every capturing cell ties its exact cell, and exact
    wins ties, so the plans are the matrix's own, with no capturing step."""
    matrix = box_matrix
    capturing = from_exact(matrix)
    for mu in (0.0, 0.3, None):
        with_capture = feedability(matrix, capturing, mu)
        exact_only = feedability(matrix, None, mu)
        assert [p.target for p in with_capture] == [p.target for p in exact_only]
        for a, b in zip(with_capture, exact_only):
            assert a.n_capturing == 0
            assert [s.steps for s in a.starts] == [s.steps for s in b.starts]
            assert a.expected_grasps == b.expected_grasps and a.share_fed == b.share_fed


def test_ties_between_targets_go_to_the_lowest_id():
    """A cube: six targets alike (equal probabilities, equal plans): 1 is best."""
    matrix = transition_matrix(_box((1.0, 1.0, 1.0)))
    plans = feedability(matrix, None, 0.0)
    assert [p.target for p in plans] == [p.id for p in matrix.poses]
    assert feeding_plan(matrix, None, 0.0).target == matrix.poses[0].id
    grasps = {round(p.expected_grasps, 9) for p in plans}
    assert grasps == {round(1 - 1 / 6 + 1 / 6, 9)}  # four at one grasp, one at two


def _with_probabilities(matrix, basin, solid=None):
    poses = tuple(dataclasses.replace(p, probability=basin[k],
                                      probability_solid_angle=None if solid is None
                                      else solid[k])
                  for k, p in enumerate(matrix.poses))
    return dataclasses.replace(matrix, poses=poses)


def test_probabilities_weight_the_expected_grasps(box_matrix):
    rng = np.random.default_rng(3)
    basin = rng.dirichlet(np.ones(6))
    solid = rng.dirichlet(np.ones(6))
    matrix = _with_probabilities(box_matrix, basin, solid)
    a = matrix.poses[1]
    capturing = from_exact(matrix, lower={(a.id, _anti(matrix, a).id): 0.25})
    mu = 0.3
    exact_cost = np.where(matrix.feasible(mu), matrix.min_mu, np.inf)
    cap_cost = capturing.min_mu()
    cap_cost[~(cap_cost <= mu)] = np.inf
    lengths = reference_paths(exact_cost, cap_cost)
    for estimator, weights in (("basin", basin), ("solid_angle", solid)):
        plans = feedability(matrix, capturing, mu, estimator=estimator)
        for plan in plans:
            j = matrix.index_of[plan.target]
            expect = sum(weights[i] * lengths[(i, j)][0] for i in range(6)) / weights.sum()
            assert plan.estimator == estimator
            assert plan.expected_grasps == pytest.approx(expect, rel=1e-12)
            assert [s.probability for s in plan.starts] == pytest.approx(list(weights))
            assert plan.share_fed == pytest.approx(1.0)
        # Best first: fewest expected grasps (all fed), as the reference ranks them.
        order = sorted(range(6), key=lambda j: (round(sum(
            weights[i] * lengths[(i, j)][0] for i in range(6)), 9), j))
        assert [p.target for p in plans] == [matrix.poses[j].id for j in order]
    # A missing estimate: every pose alike, and the plan says so.
    plan = feeding_plan(_with_probabilities(box_matrix, basin), None, mu, target=1,
                        estimator="solid_angle")
    assert plan.estimator == "uniform"
    assert [s.probability for s in plan.starts] == pytest.approx([1 / 6] * 6)


@pytest.fixture(scope="module")
def counter_two_poses():
    """issue #9's counter without its 62 rim poses: its two faces, opposite."""
    part = load_part(COUNTER)
    return transition_matrix(part, GripperOptions(min_tip_angle=2.0))


def test_unfeedable_parts_and_removed_poses_count_as_not_fed(counter_two_poses):
    matrix = counter_two_poses
    one, two = (p.id for p in matrix.poses)
    removed = sum(p.probability for p in matrix.removed_poses)
    assert len(matrix.removed_poses) == 62 and removed > 0
    p = {s.id: s.probability for s in matrix.poses}
    plan = feeding_plan(matrix, None, None, target=two)
    assert plan.start(one).steps is None and plan.start(one).grasps is None
    assert plan.share_fed == pytest.approx(p[two])
    assert plan.share_unfed == pytest.approx(p[one] + removed)
    assert plan.share_fed + plan.share_unfed == pytest.approx(1.0)
    assert plan.expected_grasps == 0.0  # the only parts fed landed on the target
    # A capturing inversion feeds both faces; the rim's parts stay unfed.
    capturing = from_exact(matrix, lower={(one, two): 0.3, (two, one): 0.4})
    plan = feeding_plan(matrix, capturing, 0.5, target=two)
    assert plan.start(one).grasps == 1 and plan.start(one).steps[0].kind == "capturing"
    assert plan.share_fed == pytest.approx(p[one] + p[two])
    assert plan.share_unfed == pytest.approx(removed)
    assert plan.expected_grasps == pytest.approx(p[one] / (p[one] + p[two]))
    best = feedability(matrix, capturing, 0.35)  # only 1 -> 2 at 0.35: target 2 feeds both
    assert best[0].target == two and best[0].share_fed > best[1].share_fed
    as_dict = plan.as_dict()
    assert as_dict["share_fed"] == plan.share_fed and as_dict["capturing"] is True
    assert as_dict["starts"][0]["steps"][0] == {"from": one, "to": two, "kind": "capturing",
                                                "mu_required": 0.3}


def test_nothing_fed_has_no_expected_grasps():
    plan = FeedingPlan(1, 0.5, (), math.inf, 0.0, 1.0, "basin")
    assert plan.as_dict()["expected_grasps"] is None and plan.worst_mu == 0.0


def test_counter_against_graph_search(tmp_path):
    """64 poses, random faked capturing cells: grasps against scipy's breadth-first
    search, friction against min-max products of the step costs."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import shortest_path

    matrix = transition_matrix(load_part(COUNTER))
    rng = np.random.default_rng(11)
    m = matrix.n_poses
    pairs = [(s.id, t.id) for s in matrix.poses for t in matrix.poses if s is not t]
    picked = rng.choice(len(pairs), size=200, replace=False)
    lower = {pairs[k]: float(rng.uniform(0.0, 0.6)) for k in picked}
    capturing = from_exact(matrix, lower=lower)
    mu = 0.3
    exact = np.where(matrix.feasible(mu), matrix.min_mu, np.inf)
    cap = capturing.min_mu()
    cap[~(cap <= mu)] = np.inf
    step = np.fmin(exact, cap)
    np.fill_diagonal(step, np.inf)
    hops = shortest_path(csr_matrix(np.isfinite(step).astype(float)), unweighted=True)
    # friction[k][i, j]: least largest step over walks of exactly k grasps.
    friction = [np.where(np.eye(m, dtype=bool), 0.0, np.inf)]
    for _ in range(int(np.nanmax(np.where(np.isfinite(hops), hops, np.nan)))):
        friction.append(np.min(np.maximum(friction[-1][:, :, None], step[None, :, :]), axis=1))
    plans = feedability(matrix, capturing, mu)
    assert sorted(p.target for p in plans) == [p.id for p in matrix.poses]
    weights = np.array([p.probability for p in matrix.poses])
    for plan in plans:
        j = matrix.index_of[plan.target]
        fed = np.isfinite(hops[:, j])
        for i, start in enumerate(plan.starts):
            if not fed[i]:
                assert start.steps is None
                continue
            assert start.grasps == hops[i, j]
            assert start.mu == friction[int(hops[i, j])][i, j]
            # Each step's friction is its kind's cell's.
            for st in start.steps:
                a, b = matrix.index_of[st.source], matrix.index_of[st.target]
                assert st.mu == (exact[a, b] if st.kind == "exact" else cap[a, b])
        assert plan.share_fed == pytest.approx(weights[fed].sum(), abs=1e-12)
        assert plan.expected_grasps == pytest.approx(
            (weights[fed] * hops[fed, j]).sum() / weights[fed].sum(), rel=1e-12)


def test_the_matrix_feeding_summary_is_the_feeding_plans(box_matrix):
    for mu in (0.0, 0.5, None):
        summaries = box_matrix.feeding(mu)
        assert summaries == [p.summary() for p in feedability(box_matrix, None, mu)]


def test_bad_targets_friction_and_estimators_are_user_errors(counter_two_poses, box_matrix):
    with pytest.raises(UserError, match="no planned pose 99"):
        feeding_plan(box_matrix, None, 0.5, target=99)
    with pytest.raises(UserError, match="tip-angle filter"):
        feeding_plan(counter_two_poses, None, 0.5, target=counter_two_poses.removed_poses[0].id)
    for mu in (float("nan"), -0.1, "0.5"):
        with pytest.raises(UserError, match="friction"):
            feeding_plan(box_matrix, None, mu, target=1)
    with pytest.raises(UserError, match="estimator"):
        feedability(box_matrix, None, 0.5, estimator="rolls")
    assert feeding_plan(box_matrix, None, math.inf, target=1).mu is None


def test_capturing_cells_of_other_poses_are_refused(box_matrix):
    from planner.identity import relabel

    other = relabel(box_matrix, {p.id: 7 - p.id for p in box_matrix.poses})
    with pytest.raises(ValueError, match="other poses"):
        feedability(box_matrix, from_exact(other), 0.5)


def test_relabelled_matrices_feed_alike(box_matrix):
    """planner.identity: the exact and capturing matrices renumbered by one labelling
    give the same plans under the new numbers."""
    from planner.identity import relabel, relabel_capturing

    a = box_matrix.poses[2]
    capturing = from_exact(box_matrix, lower={(a.id, _anti(box_matrix, a).id): 0.1})
    labels = {p.id: 40 - 3 * p.id for p in box_matrix.poses}  # reversed, with gaps
    matrix, cap = relabel(box_matrix, labels), relabel_capturing(capturing, labels)
    assert [p.id for p in cap.poses] == sorted(labels.values()) == [p.id for p in matrix.poses]
    for (s, t), cell in capturing.cells.items():
        moved = cap.cell(labels[s], labels[t])
        assert (moved.source, moved.target, moved.min_mu) == (labels[s], labels[t], cell.min_mu)
    before = {p.target: p for p in feedability(box_matrix, capturing, 0.3)}
    for plan in feedability(matrix, cap, 0.3):
        old = before[next(k for k, v in labels.items() if v == plan.target)]
        assert plan.expected_grasps == pytest.approx(old.expected_grasps)
        for start in plan.starts:
            was = old.start(next(k for k, v in labels.items() if v == start.pose.id))
            assert start.grasps == was.grasps
            assert [st.kind for st in start.steps] == [st.kind for st in was.steps]
    assert relabel_capturing(capturing, None) is capturing


def test_a_plan_says_capturing_was_considered_even_when_none_is_feasible(box_matrix):
    capturing = from_exact(box_matrix, lower={key: 0.9 for key in box_matrix.cells})
    plan = feeding_plan(box_matrix, capturing, 0.5, target=1)  # no capturing cell at 0.5
    assert plan.capturing and plan.as_dict()["capturing"] is True and plan.n_capturing == 0
    assert not feeding_plan(box_matrix, None, 0.5, target=1).capturing
