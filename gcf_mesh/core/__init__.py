"""The paper's mathematics as pure functions of arrays: no I/O, no clock, no zenoh.

Array conventions, stated once: poses are ``(3, N)`` arrays of rows ``x`` [m], ``y`` [m],
``theta`` [rad], where ``(x, y)`` is the point at distance ``d`` ahead of the wheel-axle centre
(Eq. 19); inputs are ``(2, N)`` arrays of rows ``v`` [m/s] and ``omega`` [rad/s]; planar
points and slots are ``(N, 2)`` arrays. Robots are indexed ``0..N-1`` here; the ids users see
in scenarios are mapped to indices by :mod:`gcf_mesh.scenario`.
"""
