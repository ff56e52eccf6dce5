"""Shooting and continuation from a neighbouring orbit's Jacobian (Broyden), and the crossings of a
family through a fold (flexspine.numerics.periodic / continuation; docs/periodic-orbits.md).

Checked against closed forms of textbook maps: the Henon map's fixed points
``a x^2 + (1 - b) x - 1 = 0, y = b x`` (a fold at ``a = -(1 - b)^2 / 4``) and their Jacobian's
eigenvalues, and the quadratic map ``z -> z^2 + c`` (fixed points ``(1 -+ sqrt(1 - 4 c)) / 2``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexspine.numerics import as_return_map, find_periodic_orbit
from flexspine.numerics.continuation import continue_orbits, crossings

B = 0.3
HENON = as_return_map(lambda z, p: np.array([1.0 - p[0] * z[0] ** 2 + z[1], p[1] * z[0]]), fields=("x", "y"),
                      parameters=("a", "b"))


def henon_fixed(a: float, b: float = B, sign: float = 1.0) -> np.ndarray:
    x = (-(1.0 - b) + sign * math.sqrt((1.0 - b) ** 2 + 4.0 * a)) / (2.0 * a)
    return np.array([x, b * x])


def henon_multipliers(a: float, x: float, b: float = B) -> np.ndarray:
    lam = np.linalg.eigvals(np.array([[-2.0 * a * x, 1.0], [b, 0.0]]))
    return lam[np.argsort(-np.abs(lam))]


def test_square_solve_from_a_neighbouring_jacobian():
    start = find_periodic_orbit(HENON, [0.6, 0.2], [1.4, B], tol=1e-13)
    assert start.z == pytest.approx(henon_fixed(1.4), abs=1e-12)
    assert start.shooting_jacobian is not None and start.shooting_jacobian.shape == (2, 2)
    newton = find_periodic_orbit(HENON, start.z, [1.3, B], tol=1e-12)
    warm = find_periodic_orbit(HENON, start.z, [1.3, B], tol=1e-12, update="broyden",
                               initial_jacobian=start.shooting_jacobian)
    exact = henon_fixed(1.3)
    assert warm.z == pytest.approx(exact, abs=1e-12) and newton.z == pytest.approx(exact, abs=1e-12)
    assert warm.evaluations < newton.evaluations             # one Jacobian (at the root) instead of one per step
    assert warm.jacobian_method == "central"                 # evaluated at the root: the multipliers as Newton's
    assert warm.multipliers == pytest.approx(henon_multipliers(1.3, exact[0]), abs=1e-8)
    assert warm.multipliers == pytest.approx(newton.multipliers, abs=1e-9)
    rough = find_periodic_orbit(HENON, start.z, [1.3, B], tol=1e-12, update="broyden",
                                initial_jacobian=start.shooting_jacobian, root_jacobian=False)
    assert rough.z == pytest.approx(exact, abs=1e-12) and rough.jacobian_method == "broyden"


def test_minimum_norm_search_from_an_initial_jacobian():
    # z -> z^2 + c + q with x* = 0.3 asked: a line of (c, q) with c + q = 0.21
    m = as_return_map(lambda z, p: np.array([z[0] ** 2 + p[0] + p[1]]), fields=("x",), parameters=("c", "q"))
    fix = lambda z, p: [z[0] - 0.3]                                             # noqa: E731
    J0 = np.array([[2 * 0.1 - 1.0, 1.0, 1.0], [1.0, 0.0, 0.0]])                # eq. 7 at the guess, exactly
    cold = find_periodic_orbit(m, [0.1], [0.5, 0.5], free=("c", "q"), constraints=fix, minimum_norm=True,
                               update="broyden", tol=1e-12)
    warm = find_periodic_orbit(m, [0.1], [0.5, 0.5], free=("c", "q"), constraints=fix, minimum_norm=True,
                               update="broyden", tol=1e-12, initial_jacobian=J0)
    for o in (cold, warm):
        assert o.z[0] == pytest.approx(0.3, abs=1e-12) and o.p.sum() == pytest.approx(0.21, abs=1e-12)
    assert warm.evaluations < cold.evaluations


def test_initial_jacobian_input_checks():
    with pytest.raises(ValueError, match="initial_jacobian is used only with update='broyden'"):
        find_periodic_orbit(HENON, [0.6, 0.2], [1.4, B], initial_jacobian=np.eye(2))
    with pytest.raises(ValueError, match=r"initial_jacobian must be a finite array of shape \(2, 2\)"):
        find_periodic_orbit(HENON, [0.6, 0.2], [1.4, B], update="broyden", initial_jacobian=np.eye(3))
    with pytest.raises(ValueError, match="initial_jacobian must be a finite"):
        find_periodic_orbit(HENON, [0.6, 0.2], [1.4, B], update="broyden", initial_jacobian=np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="root_jacobian=False is used only with update='broyden'"):
        find_periodic_orbit(HENON, [0.6, 0.2], [1.4, B], root_jacobian=False)
    with pytest.raises(ValueError, match="update='broyden' is used only with minimum_norm"):
        find_periodic_orbit(HENON, [0.6, 0.2], [1.4, B], update="broyden")
    o = find_periodic_orbit(HENON, [0.6, 0.2], [1.4, B])
    with pytest.raises(ValueError, match="update must be"):
        continue_orbits(HENON, o, "a", [1.4, 1.3], update="secant")


@pytest.mark.parametrize("update", ["newton", "broyden"])
def test_arclength_through_the_henon_fold(update):
    """From the lower fixed point at a = -0.05 towards smaller a, past the fold at a = -0.1225,
    and back on the upper sheet: both fixed points at a = -0.05 and -0.1 are crossings."""
    a0 = -0.05
    start = find_periodic_orbit(HENON, henon_fixed(a0) + 1e-3, [a0, B], tol=1e-12)
    assert start.z == pytest.approx(henon_fixed(a0), abs=1e-12)
    fam = continue_orbits(HENON, start, "a", [-0.045, -0.2], method="arclength", step=0.2, max_step=1.0,
                          max_points=300, tol=1e-12, update=update)
    assert len(fam.folds) == 1, fam.stop_reason
    i = fam.folds[0]
    a_fold = -(1.0 - B) ** 2 / 4.0
    a = fam.table["a"]
    assert min(a) == min(a[i], a[i + 1]) and abs(min(a) - a_fold) < 5e-3       # the fold between i, i + 1
    for value in (-0.05, -0.1):
        hits = crossings(fam, value)
        assert len(hits) == 2                                                   # one per sheet
        found = []
        for _, _, z, p in hits:
            o = find_periodic_orbit(HENON, z, p, tol=1e-12)
            found.append(o.z[0])
            assert o.multipliers == pytest.approx(henon_multipliers(value, o.z[0]), abs=1e-7)
        want = sorted([henon_fixed(value, sign=1.0)[0], henon_fixed(value, sign=-1.0)[0]])
        assert sorted(found) == pytest.approx(want, rel=1e-10)
    for o in fam.orbits:                                                        # every point is a fixed point
        ax = float(o.p[0])
        assert ax * o.z[0] ** 2 + (1.0 - B) * o.z[0] - 1.0 == pytest.approx(0.0, abs=1e-9)
        assert o.shooting_jacobian is not None and o.shooting_jacobian.shape == (2, 2)


def test_broyden_arclength_needs_fewer_evaluations_and_gives_the_same_family():
    m = as_return_map(lambda z, p: z ** 2 + p[0], fields=("x",), parameters=("c",))
    o = find_periodic_orbit(m, [0.0], [0.0], tol=1e-13)
    fams = {u: continue_orbits(m, o, "c", [0.0, 0.5], method="arclength", step=0.05, tol=1e-13, update=u)
            for u in ("newton", "broyden")}
    for fam in fams.values():
        assert fam.folds and fam.table["x"][-1] > 0.5
        for x, c in zip(fam.table["x"], fam.table["c"]):
            assert x * x + c - x == pytest.approx(0.0, abs=1e-12)
    evals = {u: sum(orb.evaluations for orb in f.orbits[1:]) / (len(f.orbits) - 1) for u, f in fams.items()}
    assert evals["broyden"] < evals["newton"]
    (i, w, z, p), (j, _, z2, _) = crossings(fams["broyden"], 0.2)
    assert 0 <= w < 1 and i < j
    want = [(1 - math.sqrt(0.2)) / 2, (1 + math.sqrt(0.2)) / 2]
    assert sorted([z[0], z2[0]]) == pytest.approx(want, abs=2e-2)             # the interpolated starts
    fixed = sorted(float(find_periodic_orbit(m, zz, p, tol=1e-13).z[0]) for zz in (z, z2))
    assert fixed == pytest.approx(want, abs=1e-12)                             # corrected at c = 0.2
    with pytest.raises(ValueError, match="value must be"):
        crossings(fams["newton"], math.nan)
    with pytest.raises(ValueError, match="family must be an OrbitFamily"):
        crossings([], 0.2)
