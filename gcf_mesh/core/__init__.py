"""The paper's mathematics as pure functions of arrays: no I/O, no clock, no zenoh.

Array conventions, stated once: poses are ``(3, N)`` arrays of rows ``x`` [m], ``y`` [m],
``theta`` [rad], where ``(x, y)`` is the point at distance ``d`` ahead of the wheel-axle centre
(Eq. 19); inputs are ``(2, N)`` arrays of rows ``v`` [m/s] and ``omega`` [rad/s]; planar
points and slots are ``(N, 2)`` arrays. Robots are indexed ``0..N-1`` here; the ids users see
in scenarios are mapped to indices by :mod:`gcf_mesh.scenario`.

What a robot process needs runs in plain Python, without numpy (about 14 MB of its memory):
one robot's tick (:mod:`~gcf_mesh.core.scalar`), the path laws (:mod:`~gcf_mesh.core.paths`),
the gains' checks (:mod:`~gcf_mesh.core.gains`), the shapes (:mod:`~gcf_mesh.core.shapes`),
whom it hears (:mod:`~gcf_mesh.core.graph`) and the slot assignment
(:mod:`~gcf_mesh.core.assignment`); unit tests hold each to the numpy functions.
"""
