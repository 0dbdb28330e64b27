"""Closed-form solution of the paper's eq. (7), ``y'' + p e^-y - r e^y = 0`` (``y = ln nu``).

The first integral is ``nu'^2 = f(nu) = 2 r nu^3 + 2 h nu^2 + 2 p nu`` (``h`` is the energy of
the initial data), so ``nu(tau)`` is an elliptic function of time. The orbit through
``(nu0, nu0')`` stays in one interval of ``f >= 0``: from a turning point ``a >= 0`` below
(``0`` is always a root of ``f``) to a turning point ``b`` above or to infinity (reached in
finite time when ``r > 0``). It is written as ``nu = a + scale * G(psi)``, ``psi = psi0 +
omega tau``, with ``G`` the square of a Jacobi function of parameter ``m``:

===========================  ====================  ============================================
motion                       ``G``, centred at     ``m`` (``e`` the other roots of ``f``)
===========================  ====================  ============================================
bounded, ``r > 0``           ``sn^2``, bottom      ``(b - a) / (e - a)``, third root ``e > b``
bounded, ``r < 0``           ``cn^2``, top         ``(b - a) / (b - e)``, third root ``e < a``
to infinity, real roots      ``cs^2``, pole        ``(e2 - e3) / (a - e3)``, ``e3 <= e2 <= a``
to infinity, complex pair    ``cs^2 nd^2``, pole   ``(1 + Re e / |e|) / 2``, and ``a = 0``
bounded, ``r = 0``           ``sn^2``, bottom      ``0``
to infinity, ``r = 0``       ``sinh^2``, bottom    ``1`` (``sc^2``)
===========================  ====================  ============================================

Each kernel is centred at the end of the motion that cannot be a double root of ``f`` (the
bottom when the third root lies above, the top when it lies below, the pole when the others
lie below), so the limits the paper leaves out are values of ``m``, not singular formulas:
``p -> 0`` is a double root at ``nu = 0`` (``m -> 0`` or ``1``; at ``p = 0`` the Liouville
branches ``sin``, ``sh``, ``ch`` of eq. (8) exactly), ``r -> 0`` sends a root to infinity
(``m -> 0`` or ``1``), a double root of ``f`` is ``m = 1`` (an asymptotic approach). The
remaining exact degeneracies are elementary: equilibrium (``constant``), ``r = 0``, ``p = 0``
(``exponential``, ``nu0 exp(y0' tau)``), ``r = h = 0`` (``parabolic``) and a triple root at 0
(``rational``, ``nu0 / (1 - y0' tau / 2)^2``).

Numerics. The work is done in ``x = nu / nu0`` and ``s = omega_s tau`` with
``omega_s^2 = max(|r| nu0, |p| / nu0, y0'^2)``. The roots of ``f`` are found about ``x = 0`` and
about ``x = 1`` (there from a quadratic whose constant term is exactly ``y0'^2 / 2``) and every
root and root difference is taken from the form in which it is exact: the distance from
``nu0`` to a nearby turning point (the physical case ``r nu0 >> y0'^2``) and the small root
``~ -p / h`` keep full relative precision. The Jacobi functions come from the descending Gauss
transformation run on ``m`` for ``m <= 1/2`` and, for ``m > 1/2``, on ``1 - m`` at imaginary
argument (Jacobi's imaginary transformation, real in ``sinh``/``asinh``), so that ``m`` within
``1e-300`` of 1 costs nothing. The phase is carried as ``q K + f`` (integer ``q``, ``|f| <= K/2``),
the offset from the nearer of the anchors ``0`` and ``K``; the functions are evaluated at ``|f|``
and moved to the anchor ``K`` by the quarter-period shift (``sn, cn, dn (K - y) = cd y,
k' sd y, k' nd y``), and the initial offset is Carlson's ``RF`` of root differences from
whichever anchor is nearer (``K - F(phi) = sqrt(1 - S) RF(m1 S, m1, 1 - m S)``,
``S = sn^2``): a start or a pass close to a turning point keeps its relative precision.

``theta = integral_0^tau nu`` uses antiderivatives of each ``G`` that are sums of non-negative
Carlson ``RD`` terms, e.g. ``integral_0^u sn^2 = sn^3 RD(cn^2, dn^2, 1) / 3`` and
``integral_0^u sc^2 = sn^3 RD(dn^2, 1, cn^2) / 3``, anchored where ``G`` is small (for ``cn^2``
the top or the bottom, whichever integral is smaller), continued over half periods with the
complete integrals, and differenced as ``(integer) * I(K) + (small remainders)``: nothing of
order ``1 / m`` or ``1 / (1 - m)`` cancels. Below an eighth of the radius of convergence of the
Taylor series of ``nu`` at ``tau = 0`` (where two antiderivatives would be differenced at
nearby points) ``theta`` is the integral of that series, 30 terms from eq. (B).

Accuracy (measured against a 60-digit Taylor integration on every configuration and on 1500
random ones): ``nu`` and ``theta`` to a few 1e-14 relative. Two losses are the problem's own:
near a blow-up or a zero at ``tau*`` the relative error grows like ``1e-16 tau* / |tau* - tau|``
(the rounding of the time itself), and an orbit passing near a double root of ``f`` moves by as
much under a one-ulp change of its inputs (``m`` then depends on ``h^2 - 4 r p``, which cancels).
``nu`` and ``theta`` are NaN outside ``(tau_back, tau_singular_s)``, the open interval about 0
free of blow-ups and zeros (negative ``tau`` runs the orbit backwards).
"""

from core.methods.analytic.elliptic.evaluation import (
    EllipticSolution,
    identify_coefficients,
    solve_elliptic,
)

__all__ = ["EllipticSolution", "identify_coefficients", "solve_elliptic"]
