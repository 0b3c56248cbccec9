"""Formation shapes as slots in the formation frame (x forward, y left, anchor at the origin,
anchor excluded), polar form (Eq. 20), world transform and slot assignment.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from gcf_mesh.core.formations import (
    SHAPES,
    assign_slots,
    from_polar,
    shape_slots,
    slots_to_world,
    to_polar,
)

S = 1.5  # spacing [m] used in the hand computations below
R3 = math.sqrt(3.0)
R2 = math.sqrt(2.0)


def assert_same_points(actual: np.ndarray, expected: list[tuple[float, float]]) -> None:
    """Same points in the same order."""
    np.testing.assert_allclose(actual, np.array(expected, dtype=float).reshape(-1, 2), atol=1e-12)


def pairwise_min_distance(points: np.ndarray) -> float:
    return min(
        (math.dist(p, q) for p, q in itertools.combinations(points.tolist(), 2)),
        default=math.inf,
    )


# --------------------------------------------------------------------------- all shapes


def test_shapes_lists_the_paper_formations() -> None:
    assert set(SHAPES) == {
        "line",
        "wedge",
        "column",
        "triangle",
        "double_row",
        "rectangle",
        "circle",
        "spiral",
    }


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("n", [0, 1, 5, 12])
def test_every_shape_has_n_distinct_slots_off_the_anchor(shape: str, n: int) -> None:
    slots = shape_slots(shape, n, S)
    assert slots.shape == (n, 2)
    assert slots.dtype == np.float64
    assert np.all(np.isfinite(slots))
    if n:
        # None at the anchor (origin), and no two robots share a slot.
        assert np.hypot(slots[:, 0], slots[:, 1]).min() > 1e-9
    if n > 1:
        assert pairwise_min_distance(slots) > 1e-9


@pytest.mark.parametrize("shape", SHAPES)
def test_every_shape_scales_linearly_with_spacing(shape: str) -> None:
    # All definitions are in units of s: doubling s doubles every slot.
    np.testing.assert_allclose(shape_slots(shape, 7, 2 * S), 2 * shape_slots(shape, 7, S))


# --------------------------------------------------------------------------- each shape


def test_line() -> None:
    # Abreast, alternately left (+y) and right (-y): (0, s), (0, -s), (0, 2s), (0, -2s), ...
    assert_same_points(
        shape_slots("line", 5, S), [(0, S), (0, -S), (0, 2 * S), (0, -2 * S), (0, 3 * S)]
    )


def test_column() -> None:
    # One behind the other: (-s, 0), (-2s, 0), (-3s, 0).
    assert_same_points(shape_slots("column", 3, S), [(-S, 0), (-2 * S, 0), (-3 * S, 0)])


def test_wedge() -> None:
    # Arms at 45 degrees behind the anchor; rank k at distance k*s, so each coordinate is
    # k*s/sqrt2 in magnitude, left (+y) first.
    c = S / R2
    assert_same_points(
        shape_slots("wedge", 4, S), [(-c, c), (-c, -c), (-2 * c, 2 * c), (-2 * c, -2 * c)]
    )
    slots = shape_slots("wedge", 6, S)
    dist, bearing = to_polar(slots)
    np.testing.assert_allclose(dist, [S, S, 2 * S, 2 * S, 3 * S, 3 * S])
    np.testing.assert_allclose(np.abs(bearing), 3 * math.pi / 4)  # 135 deg: 45 deg off aft


def test_triangle_two_followers_equilateral() -> None:
    # Row 1, s*sqrt3/2 behind, at y = +s/2 (left) then -s/2: all sides s.
    slots = shape_slots("triangle", 2, S)
    assert_same_points(slots, [(-S * R3 / 2, S / 2), (-S * R3 / 2, -S / 2)])
    anchor, b, c = (0.0, 0.0), tuple(slots[0]), tuple(slots[1])
    for p, q in [(anchor, b), (anchor, c), (b, c)]:
        assert math.dist(p, q) == pytest.approx(S, abs=1e-12)


def test_triangle_five_followers_fill_rows_one_and_two() -> None:
    # Row 1 (2 robots) at x = -s sqrt3/2, y = +-s/2; row 2 (3 robots) at x = -s sqrt3,
    # y = s, 0, -s, left to right.
    h = S * R3 / 2
    assert_same_points(
        shape_slots("triangle", 5, S),
        [(-h, S / 2), (-h, -S / 2), (-2 * h, S), (-2 * h, 0), (-2 * h, -S)],
    )
    # 9 followers fill rows 1..3 (2 + 3 + 4); nearest neighbours all exactly s apart.
    slots = shape_slots("triangle", 9, S)
    assert pairwise_min_distance(np.vstack(([0.0, 0.0], slots))) == pytest.approx(S)
    np.testing.assert_allclose(slots[5:, 0], -3 * h)
    np.testing.assert_allclose(slots[5:, 1], [1.5 * S, 0.5 * S, -0.5 * S, -1.5 * S])


def test_double_row() -> None:
    # Two columns s apart, anchor heads the left one (y = 0); the right column is at
    # y = -s. Follower 1 beside the anchor, then alternately left/right going back.
    assert_same_points(
        shape_slots("double_row", 5, S),
        [(0, -S), (-S, 0), (-S, -S), (-2 * S, 0), (-2 * S, -S)],
    )


def test_rectangle_five_followers_is_2_by_3_grid() -> None:
    # 6 robots, aspect 0.5: perimeter 6s = 2 (W + W/2) -> W = 2s, depth s. Clockwise from
    # the front middle, s apart along the perimeter: front-right corner (0, -s), back-right
    # (-s, -s), back middle (-s, 0), back-left (-s, s), front-left (0, s).
    slots = shape_slots("rectangle", 5, S)
    assert_same_points(slots, [(0, -S), (-S, -S), (-S, 0), (-S, S), (0, S)])


def rectangle_arc(p: np.ndarray, width: float, depth: float) -> float:
    """Clockwise perimeter distance from the front middle (0, 0) to p, which must lie on
    the rectangle x in [-depth, 0], y in [-width/2, width/2]; fails otherwise."""
    x, y = float(p[0]), float(p[1])
    hw, tol = width / 2, 1e-9
    assert -depth - tol <= x <= tol and -hw - tol <= y <= hw + tol
    if abs(x) < tol and y <= tol:  # front edge, right half
        return -y
    if abs(y + hw) < tol:  # right edge
        return hw - x
    if abs(x + depth) < tol:  # back edge
        return hw + depth + (y + hw)
    if abs(y - hw) < tol:  # left edge
        return hw + depth + width + (x + depth)
    if abs(x) < tol:  # front edge, left half
        return hw + 2 * depth + width + (hw - y)
    raise AssertionError(f"{p} is not on the rectangle perimeter")


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 7, 10, 13])
def test_rectangle_points_on_perimeter_evenly_spaced(n: int) -> None:
    # n + 1 robots s apart around a perimeter of (n + 1) s = 2 (W + W/2): W = (n + 1) s / 3,
    # depth W / 2. Follower k sits at clockwise arc k*s from the anchor.
    width = (n + 1) * S / 3
    depth = width / 2
    slots = shape_slots("rectangle", n, S)
    arcs = [rectangle_arc(p, width, depth) for p in slots]
    np.testing.assert_allclose(arcs, S * np.arange(1, n + 1), atol=1e-9)


@pytest.mark.parametrize("n", [1, 2, 5, 9])
def test_circle_all_points_on_one_circle_chord_s(n: int) -> None:
    # n + 1 robots on a regular polygon of side s: radius r = s / (2 sin(pi/(n+1))),
    # centre (-r, 0) straight behind the anchor.
    total = n + 1
    r = S / (2 * math.sin(math.pi / total))
    pts = np.vstack(([0.0, 0.0], shape_slots("circle", n, S)))
    np.testing.assert_allclose(np.hypot(pts[:, 0] + r, pts[:, 1]), r, atol=1e-12)
    # Going round in order (anchor, 1, ..., n, back to the anchor) every chord is s.
    loop = np.vstack((pts, pts[:1]))
    np.testing.assert_allclose(np.hypot(*np.diff(loop, axis=0).T), S, atol=1e-12)


def test_circle_hand_values() -> None:
    # n = 1: two robots s apart, follower straight behind at (-s, 0).
    assert_same_points(shape_slots("circle", 1, S), [(-S, 0)])
    # n = 3: a square of side s, r = s/sqrt2, centre (-s/sqrt2, 0); followers at angles
    # 90, 180, 270 deg about it: (-r, r), (-2r, 0), (-r, -r).
    r = S / R2
    assert_same_points(shape_slots("circle", 3, S), [(-r, r), (-2 * r, 0), (-r, -r)])


def test_spiral() -> None:
    # r_k = k s and bearing pi + k turn, turn = pi/3 (default).
    n = 5
    slots = shape_slots("spiral", n, S)
    k = np.arange(1, n + 1)
    dist, bearing = to_polar(slots)
    np.testing.assert_allclose(dist, k * S, atol=1e-12)
    expected_bearing = np.angle(np.exp(1j * (math.pi + k * math.pi / 3)))
    np.testing.assert_allclose(np.angle(np.exp(1j * (bearing - expected_bearing))), 0, atol=1e-12)
    # k = 1: bearing 4pi/3 -> (s cos 240deg, s sin 240deg) = (-s/2, -s sqrt3/2).
    # k = 2: bearing 5pi/3 -> (2s * 1/2, -2s sqrt3/2) = (s, -s sqrt3).
    assert_same_points(slots[:2], [(-S / 2, -S * R3 / 2), (S, -S * R3)])


# --------------------------------------------------------------------------- polar, world


def test_to_polar_hand_value() -> None:
    # (-1, 1): l = sqrt(1 + 1) = sqrt2, phi = atan2(1, -1) = 3pi/4.
    dist, bearing = to_polar([[-1.0, 1.0]])
    assert dist[0] == pytest.approx(R2)
    assert bearing[0] == pytest.approx(3 * math.pi / 4)
    # (0, -2): l = 2, phi = -pi/2; (-3, 0): l = 3, phi = pi.
    dist, bearing = to_polar([[0.0, -2.0], [-3.0, 0.0]])
    np.testing.assert_allclose(dist, [2, 3])
    np.testing.assert_allclose(bearing, [-math.pi / 2, math.pi])


def test_from_polar_hand_value_and_round_trip() -> None:
    # l = sqrt2, phi = 3pi/4 -> (sqrt2 cos 135deg, sqrt2 sin 135deg) = (-1, 1).
    np.testing.assert_allclose(from_polar([R2], [3 * math.pi / 4]), [[-1.0, 1.0]], atol=1e-12)
    rng = np.random.default_rng(7)
    slots = rng.uniform(-5, 5, size=(20, 2))
    np.testing.assert_allclose(from_polar(*to_polar(slots)), slots, atol=1e-12)
    for shape in SHAPES:
        s = shape_slots(shape, 6, S)
        np.testing.assert_allclose(from_polar(*to_polar(s)), s, atol=1e-12)


def test_slots_to_world() -> None:
    # Anchor at (1, 2) heading pi/2 (+y): forward slot (1, 0) -> (1, 2 + 1) = (1, 3);
    # left slot (0, 1) -> left of +y is -x: (0, 2); behind (-2, 0) -> (1, 0);
    # right (0, -1) -> (2, 2).
    world = slots_to_world([1.0, 2.0, math.pi / 2], [[1, 0], [0, 1], [-2, 0], [0, -1]])
    np.testing.assert_allclose(world, [[1, 3], [0, 2], [1, 0], [2, 2]], atol=1e-12)
    # Eq. 20 in polar: x_d = x_L + l cos(th_L + phi), y_d = y_L + l sin(th_L + phi).
    # Anchor (0, 0, pi), slot l = 2, phi = pi/2 (left): th + phi = 3pi/2 -> (0, -2).
    world = slots_to_world([0.0, 0.0, math.pi], from_polar([2.0], [math.pi / 2]))
    np.testing.assert_allclose(world, [[0, -2]], atol=1e-12)


# --------------------------------------------------------------------------- assignment


def test_assign_slots_crossed_three_robots() -> None:
    # Robots at x = 0, 10, 20 on y = 0; targets listed as x = 20, 0, 10 on y = 1.
    # Straight up is optimal (cost 1 + 1 + 1 = 3): robot 0 -> target 1, 1 -> 2, 2 -> 0.
    positions = [[0, 0], [10, 0], [20, 0]]
    targets = [[20, 1], [0, 1], [10, 1]]
    np.testing.assert_array_equal(assign_slots(positions, targets), [1, 2, 0])


def test_assign_slots_beats_greedy() -> None:
    # Robots A = (0, 0), B = (2, 0); targets T0 = (1, 0), T1 = (-2, 0).
    # Greedy from A takes its nearest T0 (1), leaving B -> T1 (16): total 17.
    # The optimum crosses: A -> T1 (4), B -> T0 (1): total 5. Expected perm [1, 0].
    perm = assign_slots([[0, 0], [2, 0]], [[1, 0], [-2, 0]])
    np.testing.assert_array_equal(perm, [1, 0])
    assert perm.dtype == np.intp


def test_assign_slots_brute_force_small_case() -> None:
    # 4 robots: check the returned permutation's squared cost equals the minimum over all
    # 24 permutations (enumerated here independently).
    rng = np.random.default_rng(3)
    p = rng.uniform(-3, 3, (4, 2))
    t = rng.uniform(-3, 3, (4, 2))

    def cost(perm: tuple[int, ...] | np.ndarray) -> float:
        return float(sum(((p[k] - t[perm[k]]) ** 2).sum() for k in range(4)))

    best = min(cost(q) for q in itertools.permutations(range(4)))
    perm = assign_slots(p, t)
    assert sorted(perm.tolist()) == [0, 1, 2, 3]
    assert cost(perm) == pytest.approx(best)


def test_assign_slots_empty() -> None:
    assert assign_slots(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)


def test_assign_slots_rejects_mismatched_counts() -> None:
    with pytest.raises(ValueError, match="must both be"):
        assign_slots([[0, 0], [1, 1], [2, 2]], [[0, 0], [1, 1]])


def test_assign_slots_rejects_points_given_as_columns() -> None:
    positions = np.array([[0.0, 10.0, 20.0], [0.0, 0.0, 0.0]])  # (2, 3): x row, y row
    targets = np.array([[20.0, 1.0], [0.0, 1.0], [10.0, 1.0]])  # (3, 2)
    with pytest.raises(ValueError):
        assign_slots(positions, targets)


# --------------------------------------------------------------------------- validation


def test_shape_slots_rejects_unknown_shape() -> None:
    with pytest.raises(ValueError, match=r"unknown formation shape 'hexagon'"):
        shape_slots("hexagon", 3, 1.0)


@pytest.mark.parametrize("n", [-1, -5])
def test_shape_slots_rejects_negative_n(n: int) -> None:
    with pytest.raises(ValueError, match=r"n must be >= 0"):
        shape_slots("line", n, 1.0)


@pytest.mark.parametrize("spacing", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_shape_slots_rejects_bad_spacing(spacing: float) -> None:
    with pytest.raises(ValueError, match=r"spacing must be a finite number > 0"):
        shape_slots("circle", 3, spacing)
