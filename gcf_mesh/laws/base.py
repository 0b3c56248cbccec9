"""What every formation law provides, and the one shape of a run's result.

A law is a :class:`Law`: a bundle of functions that the rest of gcf-mesh calls and never
looks behind. ``sim`` calls :attr:`Law.simulate`; ``up``'s robot processes call
:attr:`Law.controller`; the supervisor and ``analyze`` measure with :attr:`Law.meter`;
the registry (:mod:`gcf_mesh.laws`) parses a scenario with :attr:`Law.parse` or, for a law of
the leader-follower formation task, with :attr:`Law.read_controller` on the formation
scenario's ``controller`` section. Each law lives in its own folder under ``gcf_mesh/laws/``;
its pure mathematics live in :mod:`gcf_mesh.core` (the reference every fast path is tested
against).

Every law's in-process run is a :class:`Run` and every summary, in process or measured
live, has the same shape (:func:`gcf_mesh.summary.robot_summary`): per measured robot its
``convergence_time`` [s], final ``error`` and ``peak_error`` [m], and
``lyapunov_increases`` (the samples at which the law's own Lyapunov candidate ``V``
grew), plus what a law adds in :attr:`Run.extras`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from gcf_mesh.errors import ScenarioError
from gcf_mesh.messages import RobotState
from gcf_mesh.summary import robot_summary, sample_time

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from gcf_mesh.measurement import TickMeter
    from gcf_mesh.scenario import ControllerReader, RunSpec

    FloatArray = NDArray[np.float64]

__all__ = [
    "Controller",
    "Frame",
    "Inputs",
    "Law",
    "Pose",
    "Run",
    "Tick",
    "require_ideal_network",
]

Pose = tuple[float, float, float]
"""``(x [m], y [m], theta [rad])``."""

Inputs = tuple[float, float]
"""``(v [m/s], omega [rad/s])``."""

Frame = tuple[float, float, float]
"""A formation-frame estimate ``(theta_F [rad], v_F [m/s], omega_F [rad/s])``."""

Tick = tuple[Inputs, Frame, tuple[float, float]]
"""``((v, omega), (theta_F, v_F, omega_F), (x_ref, y_ref))``: the saturated command, the
formation-frame estimate and the reference point [m] a robot publishes."""


class Controller(Protocol):
    """One robot's law in a robot process. ``slot`` is published in its states (a
    formation law: the slot [m]; PFC: its radius ``R_i`` [m] and gap ``a*_i`` [rad]), and
    so is ``path_index``."""

    slot: tuple[float, float]

    @property
    def path_index(self) -> int:
        """The path law's state the robot publishes (:attr:`~gcf_mesh.messages.RobotState.
        path_index`): a path leader's next waypoint, 0 for any other robot or a path without
        state."""
        ...

    def tick(
        self, pose: Pose, applied: Inputs, fresh: Sequence[RobotState], now: float
    ) -> Tick | None:
        """This tick's result from ``pose`` (at ``now`` [s]), the command being applied and
        the fresh neighbour states (in id order); None: cannot act (brake)."""
        ...


@dataclass(frozen=True)
class Law:
    """A formation law, as the rest of gcf-mesh sees it.

    * ``name``: what a scenario calls it (``controller.law``, or the section that only its
      files have, see ``section``) and what summaries report.
    * ``title``: one line for ``validate`` and the README.
    * ``section``: ``"controller"`` for a law of the leader-follower formation task (groups,
      a path leader, slots): the registry parses the formation scenario and hands the
      ``controller`` section to ``read_controller``. Any other name is a top-level section
      only this law's files have (PFC: ``pfc``), and ``parse`` reads the whole file.
    * ``controller(spec, robot_id, previous)``: robot ``robot_id``'s controller
      (``previous``: the one it replaces when the membership changes).
    * ``simulate(spec)``: the in-process reference run.
    * ``meter(spec, history)``: the measurement the supervisor and ``analyze`` feed.
    * ``replans``: the membership code may re-plan its scenario (robots joining, leaving).
    * ``prepare()``: readies ``simulate`` in this process (compiles or loads its compiled
      kernels); a sweep's embedded cluster calls it before starting its workers. None:
      nothing to ready.
    * ``example``: a shipped scenario (``configs/``) it runs, under ``--law`` when that file
      names another law: what the registry's own tests run for every law.
    """

    name: str
    title: str
    section: str
    controller: Callable[[RunSpec, int, Controller | None], Controller]
    simulate: Callable[[RunSpec], Run]
    meter: Callable[[RunSpec, bool], TickMeter]
    example: str
    read_controller: ControllerReader | None = None
    parse: Callable[[Any, str, str], RunSpec] | None = None
    replans: bool = False
    prepare: Callable[[], None] | None = None


@dataclass(frozen=True)
class Run:
    """A finished in-process run, sampled at every control tick.

    ``times`` ``(T,)`` [s]; ``poses`` ``(T, 3, N)`` and ``inputs`` ``(T, 2, N)`` in robot
    index order; ``error`` [m] and ``value`` (the law's Lyapunov candidate) ``(T, M)`` of
    the ``M`` robots ``measured`` (a formation law: every robot but the path leader; PFC:
    every robot); ``traces``: law-specific ``(T, M, ...)`` arrays (GCF: ``references``,
    the true slot points); ``extras``: law-specific summary fields.
    """

    spec: RunSpec
    times: FloatArray
    poses: FloatArray
    inputs: FloatArray
    measured: tuple[int, ...]
    error: FloatArray
    value: FloatArray
    traces: Mapping[str, FloatArray] = field(default_factory=dict)
    extras: Mapping[str, Any] = field(default_factory=dict)

    @property
    def convergence_times(self) -> dict[int, float | None]:
        """Per measured robot: when its ``|error|`` entered the tolerance for good [s]."""
        from gcf_mesh.core.metrics import convergence_times

        per = convergence_times(self.times, self.error, self.spec.tolerance)
        return dict(zip(self.measured, per, strict=True))

    @property
    def convergence_time(self) -> float | None:
        """The formation's convergence time [s], None if some robot never settles."""
        from gcf_mesh.core.metrics import convergence_time

        return convergence_time(self.times, self.error, self.spec.tolerance)

    @property
    def lyapunov_increases(self) -> dict[int, int]:
        """Sampled steps at which ``V`` grew, per measured robot."""
        from gcf_mesh.core.metrics import lyapunov_increases

        inc = lyapunov_increases(self.value)
        return {rid: int(n) for rid, n in zip(self.measured, inc, strict=True)}

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary (the shape of every law's, see the module docstring)."""
        per, inc = self.convergence_times, self.lyapunov_increases
        final, peak = self.error[-1], abs(self.error).max(axis=0)
        t = self.convergence_time
        return {
            "scenario": self.spec.name,
            "law": self.spec.law,
            **self.extras,
            "tolerance": self.spec.tolerance,
            "duration": float(self.times[-1]),
            # Samples t = 0 .. duration: duration / dt + 1, what a lockstep recording holds.
            "ticks": int(self.times.size),
            "converged": t is not None,
            "convergence_time": sample_time(t),
            "robots": {
                str(rid): robot_summary(per[rid], float(final[m]), float(peak[m]), inc[rid])
                for m, rid in enumerate(self.measured)
            },
        }


def require_ideal_network(spec: RunSpec, law: str) -> None:
    """Refuse ``spec`` for a law whose in-process simulator models an ideal network only
    (l-psi, PFC): rather than ignore its ``network`` section silently, a
    :class:`~gcf_mesh.errors.ScenarioError` names the first emulated link field.

    Raises
    ------
    ScenarioError
        If any link of ``spec.network`` delays or drops anything.
    """
    where = spec.network.emulated_field()
    if where is not None:
        raise ScenarioError(
            spec.source,
            where,
            f"gcf-mesh sim emulates links for gcf and kanayama only, not for {law}; run it "
            "with `gcf-mesh up` (realtime or lockstep), or simulate it without the network "
            "section",
        )
