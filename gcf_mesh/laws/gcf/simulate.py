"""The in-process reference simulator: every robot in one vectorised, deterministic loop.

It models the same information flow as the distributed runtime in lockstep mode, so the two
can be compared on one scenario. With an ideal network:

* at control tick ``k`` (time ``k * dt``) each robot reads its own pose and the states its
  neighbours published at tick ``k - 1`` (at tick 0, the announcement each robot makes on
  start: its start pose, zero velocity, and its own heading as its formation estimate);
* neighbour states are extrapolated by their age (one tick) with the senders' velocities;
  what a robot publishes as its point is its reference point or its position, as the
  scenario's ``controller.consensus`` says (:data:`gcf_mesh.core.control.CONSENSUS_MODES`);
* the path leader runs its path law; followers run the consensus reference and the tracking
  law; inputs are saturated to each robot's limits and held for the tick (zero-order hold)
  while the kinematics are integrated with RK4 at ``physics_dt``;
* ``e_f`` and ``V`` are measured at every tick against the true slots (see
  :mod:`gcf_mesh.core.metrics`);
* a scheduled formation switch (:func:`~gcf_mesh.scenario.formations_in_force`) gives every
  robot its new slot from its tick on; what neighbours heard at that tick was published with
  the slots of the tick before, as in the runtime (states carry their sender's slot).

With the scenario's ``network`` emulated (any link with latency, jitter, loss or a burst
model), every link of the runtime is emulated as its receiver emulates it in lockstep, from
the same seeded streams: every robot -> robot edge of the topology, ``plant -> robot`` (the
robot's own pose) and ``robot -> plant`` (its command); see :func:`_run_network_numpy` for the
rules, which are the robot's and the plant's. A receive capacity (``network.receiver``)
queues each follower's incoming states as its robot process does; the run's ``extras``
(and ``sim --json``) then carry ``receiver_load``: how many states reached the receivers,
waited, waited past their tick, and were dropped by a full queue. ``up --clock lockstep``
then reproduces the simulator at every tick (an integration test checks the poses to 1e-9).

The numpy functions here (:func:`_run_ideal`, :func:`_run_network_numpy`) are the
reference; ``sim`` runs both models' fixed-graph runs on a compiled kernel
(:mod:`gcf_mesh.laws.gcf.kernel`, numba) that tests hold to them to 1e-12 at every tick, and
``GCF_MESH_JIT=0`` runs the reference instead.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core import scalar
from gcf_mesh.core.control import (
    TrackingLaw,
    consensus_reference,
    create_gcf_law,
    create_kanayama_law,
    edge_consensus_reference,
    extrapolate,
    follower_inputs,
    slot_velocity,
)
from gcf_mesh.core.kinematics import point_velocity, rk4_step, saturate
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws.base import Run
from gcf_mesh.laws.formation import build_leader_law
from gcf_mesh.laws.gcf.gains import GcfControllerSpec
from gcf_mesh.laws.gcf.meter import paper_lyapunov
from gcf_mesh.laws.hearing import Hearing
from gcf_mesh.laws.slots import followers_of, measure_phases, measure_slots, switch_extras
from gcf_mesh.netem import (
    TICK_EPSILON,
    LinkConfig,
    ReceiverConfig,
    link_name,
    link_seed,
    queue_waits,
)
from gcf_mesh.netem.schedule import (
    NEVER,
    link_decisions,
    lockstep_arrivals,
    newest_usable,
    tie_ranks,
)
from gcf_mesh.scenario import (
    PLANT,
    CirclePath,
    LinePath,
    NetworkSpec,
    RunSpec,
    Scenario,
    formations_in_force,
)

__all__ = ["build_tracking_law", "measure", "simulate"]

FloatArray = NDArray[np.float64]


def build_tracking_law(scenario: Scenario) -> TrackingLaw:
    """The followers' tracking law (GCF Eq. 28 or Kanayama) with the scenario's gains."""
    c = _gains(scenario)
    if c.law == "gcf":
        return create_gcf_law(c.k_x, c.k_y, c.k_theta, c.k_a, c.k_b, scenario.d)
    return create_kanayama_law(c.k_x, c.k_y, c.k_theta)


def _gains(scenario: Scenario) -> GcfControllerSpec:
    c = scenario.controller
    if not isinstance(c, GcfControllerSpec):
        raise TypeError(f"{scenario.law} is not GCF or Kanayama")
    return c


def simulate(spec: RunSpec) -> Run:
    """Run ``spec`` in process and return every tick's state: ``error`` is ``e_f``
    (Eq. 32) and ``value`` the Lyapunov function (Eq. 29) of every follower against its true
    slot; the trace ``references`` ``(T, M, 2)`` holds the true slot points.

    With an ideal network (no latency, jitter, loss or burst on any link) the run is the
    one-tick information flow of the module docstring (:func:`_run_ideal`); otherwise every
    link is emulated as the lockstep runtime emulates it (:func:`_run_network`). Both run on
    the compiled kernel (:func:`_run_network_kernel`; a test holds it to both to 1e-12),
    but a graph that changes (``range``: :func:`_run_ideal`) and with ``GCF_MESH_JIT=0``
    (:func:`jit_enabled`)."""
    if not isinstance(spec, Scenario):
        raise TypeError("simulate runs formation scenarios")
    scenario = spec
    cut_ticks: int | None = None
    load: dict[str, int] = {}  # the receivers' queue counts, with a receive capacity
    if scenario.network.ideal and (scenario.topology_changes or not jit_enabled()):
        times, out_poses, out_inputs, cut_ticks = _run_ideal(scenario)
    elif scenario.network.ideal:  # a fixed graph: the kernel, deciding no link
        times, out_poses, out_inputs = _run_network_kernel(scenario)
    elif scenario.topology_changes:
        # The network paths emulate the topology's fixed edges; a range robot hears every
        # robot and filters by distance, which they do not model (yet).
        raise ScenarioError(
            scenario.source,
            scenario.network.emulated_field() or "network",
            "gcf-mesh sim emulates links for fixed graphs only, not topology range; run it "
            "with `gcf-mesh up` (realtime or lockstep), or simulate it without the network "
            "section",
        )
    else:
        times, out_poses, out_inputs = _run_network(scenario, load)
    phases = formations_in_force(scenario)
    lead = scenario.index(scenario.path_leader)
    ids = scenario.ids
    measured = tuple(ids[i] for i in range(len(ids)) if i != lead)
    e_f, v_lyap, refs = measure_phases(
        phases, times, out_poses, out_inputs, measure_compiled if jit_enabled() else measure
    )
    return Run(
        spec=scenario,
        times=times,
        poses=out_poses,
        inputs=out_inputs,
        measured=measured,
        error=e_f,
        value=v_lyap,
        traces={"references": refs},
        extras={
            "topology": scenario.topology_mode,
            **(
                {"cut_off_ticks": cut_ticks}
                if cut_ticks is not None and scenario.topology_changes
                else {}
            ),
            **switch_extras(scenario, times, e_f, measured),
            **({"receiver_load": load} if load else {}),
        },
    )


Trajectory = tuple[FloatArray, FloatArray, FloatArray]
"""``(times (T,) [s], poses (T, 3, N), inputs (T, 2, N))``: every tick of a run, the
robots' commands as they sent them."""


def _run_ideal(scenario: Scenario) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """Every tick on an ideal network: each robot hears its neighbours' states of the tick
    before (one tick old), knows its own pose of this tick, and the plant applies every
    command over the tick it was computed for. Returns the :data:`Trajectory` and the
    follower-ticks a follower spent cut off from everyone (``range``)."""
    n = len(scenario.robots)
    dt, d = scenario.dt, scenario.d
    lead = scenario.index(scenario.path_leader)
    fol = np.array([i for i in range(n) if i != lead], dtype=np.intp)
    hearing = Hearing(scenario, fol)  # the graph of each tick (range: from the poses)
    phases = formations_in_force(scenario)
    switches = {k: p.slot_array() for k, p in phases[1:]}
    slots = scenario.slot_array()
    pub_slots = slots  # the slots the states heard were published with
    v_max = np.array([r.v_max for r in scenario.robots])
    w_max = np.array([r.omega_max for r in scenario.robots])
    law = build_tracking_law(scenario)
    path = build_leader_law(scenario)
    age = np.full(n, dt)

    by_reference = _gains(scenario).consensus == "reference"

    poses = scenario.start_poses()
    # What each robot announced on start (see the module docstring).
    pub_points = poses[:2].T.copy()
    pub_vel = np.zeros((n, 2))
    pub_frames = np.vstack((poses[2], np.zeros(n), np.zeros(n)))
    # Range: the positions the states carry, and their estimates' stamps [s].
    pub_pos = poses[:2].T.copy()
    pub_stamp = np.full(n, -dt)
    cut_ticks = 0

    steps = scenario.steps
    times: FloatArray = dt * np.arange(steps + 1, dtype=float)
    out_poses = np.empty((steps + 1, 3, n))
    out_inputs = np.empty((steps + 1, 2, n))
    for k in range(steps + 1):
        t = float(times[k])
        slots = switches.get(k, slots)
        if hearing.changes:
            age = t - pub_stamp
        src_points, src_frames = extrapolate(pub_points, pub_vel, pub_frames, age)
        weights = hearing.rows(poses[:2].T, pub_pos, age)
        on, off = fol, fol[:0]
        if hearing.changes:
            live = weights.any(axis=1)
            on, off, weights = fol[live], fol[~live], weights[live]
        inputs = np.empty((2, n))
        frames = np.empty((3, n))
        points = poses[:2].T.copy()
        if on.size:
            ref = consensus_reference(weights, src_points, pub_slots, src_frames, slots[on], d)
            inputs[:, on], _ = follower_inputs(poses[:, on], ref, law, d)
            frames[:, on] = ref.frames
            if by_reference:
                points[on] = ref.points
        if off.size:
            # Cut off from everyone: it brakes and repeats its last estimate, stamp and all,
            # as a robot process with no fresh neighbour does.
            cut_ticks += off.size
            inputs[:, off] = 0.0
            frames[:, off] = pub_frames[:, off]
            points[off] = pub_points[off] if by_reference else points[off]
        inputs[:, lead] = path(poses[:, lead], t)
        inputs = saturate(inputs, v_max, w_max)
        frames[:, lead] = (poses[2, lead], inputs[0, lead], inputs[1, lead])
        out_poses[k] = poses
        out_inputs[k] = inputs

        # What each robot publishes at tick k, heard by its neighbours at tick k + 1.
        pub_points, pub_frames, pub_slots = points, frames, slots
        if hearing.changes:
            pub_pos = poses[:2].T.copy()
            pub_stamp = np.where(np.isin(np.arange(n), off), pub_stamp, t)
        if by_reference:
            pub_vel = slot_velocity(frames, slots, d)
        else:
            pub_vel = point_velocity(poses[2], inputs[0], inputs[1], d).T
        for _ in range(scenario.substeps):
            poses = rk4_step(poses, inputs, d, scenario.physics_dt)
    return times, out_poses, out_inputs, cut_ticks


def _run_network_numpy(scenario: Scenario, load: dict[str, int] | None = None) -> Trajectory:
    """Every tick with every link emulated exactly as the lockstep runtime emulates it
    (:class:`~gcf_mesh.nodes.robot.RobotNode`, :class:`~gcf_mesh.nodes.plant.PlantNode`):

    * every link's fate of every message is decided before the run, from the seed and the
      link's name, as the receiver's :class:`~gcf_mesh.netem.LinkModel` decides it
      (:mod:`gcf_mesh.netem.schedule`); a message of tick ``m`` delayed ``D`` is usable from
      tick ``m + max(1, ceil(D / dt))`` (a state) or ``m + ceil(D / dt)`` (a pose, a
      command), and a receiver holds the newest it has by tick;
    * with a receive capacity (``network.receiver``), the states reaching each follower are
      served by its :class:`~gcf_mesh.netem.ReceiverQueue` first, in the runtime's order
      (:class:`~gcf_mesh.nodes.runtime.Receiver`): a wait ``W`` makes a state usable from
      tick ``m + max(1, ceil((D + W) / dt))``, a full queue drops it;
    * a robot's pose is the newest pose the plant sent it, advanced by its age along the
      robot's own last command (one RK4 step); none, or older than ``max_age``: it brakes;
    * a follower uses the neighbour states it holds whose stamps are at most ``max_age``
      old, extrapolated by their age (at tick 0, and until something newer comes, each
      neighbour's start announcement); none: it brakes;
    * a robot that brakes commands zero and republishes its last estimate with that
      estimate's stamp (its pose as it believes it, or its start pose without one);
    * the plant applies over tick ``k`` the newest command it holds, zero if none or older
      than ``max_age``.
    """
    n = len(scenario.robots)
    dt, d, max_age = scenario.dt, scenario.d, scenario.max_age
    lead = scenario.index(scenario.path_leader)
    fol = np.array([i for i in range(n) if i != lead], dtype=np.intp)
    phases = formations_in_force(scenario)
    switches = {k: p.slot_array() for k, p in phases[1:]}
    slots = scenario.slot_array()
    v_max = np.array([r.v_max for r in scenario.robots])
    w_max = np.array([r.omega_max for r in scenario.robots])
    # Saturation (kinematics.saturate) as np.clip computes it, max then min, NaN staying NaN:
    # the same values in two ufunc calls, without np.clip's dispatch (10 us a call here).
    low, high = np.vstack((-v_max, -w_max)), np.vstack((v_max, w_max))
    law = build_tracking_law(scenario)
    path = build_leader_law(scenario)
    by_reference = _gains(scenario).consensus == "reference"
    steps = scenario.steps
    ticks = steps + 1
    times: FloatArray = dt * np.arange(ticks, dtype=float)
    links = _link_schedules(scenario, fol, ticks, load)
    recv, send, weight, starts = links.receiver, links.sender, links.weight, links.starts
    robots = np.arange(n)

    start = scenario.start_poses()
    poses = start.copy()
    out_poses = np.empty((ticks, 3, n))
    out_inputs = np.empty((ticks, 2, n))
    # The states each robot published, by tick + 1, as the fields of _STATE_FIELDS (row 0:
    # its start announcement: start pose, zero velocity, its own heading as its formation
    # estimate, stamp -dt); one array, so a follower's states are one gather. Only the last
    # `window` rows can be fresh (a state's stamp is never after its tick): a ring of them.
    window = _fresh_window(dt, max_age)
    ring = window + 1
    pub = np.empty((ring, n, _STATE_FIELDS))
    # Each robot's last estimate (stamp, frame, reference point): at first its announcement.
    est_stamp = np.full(n, -dt)
    est_frame = np.vstack((start[2], np.zeros(n), np.zeros(n)))
    est_ref = start[:2].T.copy()
    _publish(pub[0], est_stamp, est_ref, np.zeros((n, 2)), est_frame, slots)
    cmd = np.zeros((2, n))  # each robot's last command, along which it advances its pose
    for k in range(ticks):
        t = float(times[k])
        slots = switches.get(k, slots)
        out_poses[k] = poses

        # Each robot's pose: the newest the plant sent it, advanced by its age.
        got = links.pose[:, k]
        held = np.maximum(got, 0)
        age = t - times[held]
        has_pose = (got >= 0) & (age <= max_age)
        seen = out_poses[held, :, robots].T
        # One RK4 step of each robot's own age (rk4_step broadcasts its step as its inputs),
        # as a robot process advances its pose; a pose of this tick is used as it is.
        advanced = rk4_step(seen, cmd, d, age)  # type: ignore[arg-type]
        mine = np.where(age > 0, advanced, seen)

        inputs = np.zeros((2, n))
        acting = np.zeros(n, dtype=bool)
        if fol.size:
            # Per edge: the state the follower holds from that neighbour, and whether fresh.
            sent = links.state[:, k]
            st = pub[(sent + 1) % ring, send]
            st_age = t - st[:, 0]
            w = np.where((st_age <= max_age) & (k - sent < window), weight, 0.0)
            able = (np.add.reduceat(w, starts) > 0) & has_pose[fol]
            # A follower without a fresh state brakes: its consensus (taken over its stale
            # states, to keep every sum positive) is not used.
            w = np.where(able[recv], w, weight)
            src_points, src_frames = extrapolate(st[:, 1:3], st[:, 3:5], st[:, 5:8].T, st_age)
            ref = edge_consensus_reference(
                starts, w, src_points, st[:, 8:10], src_frames, slots[fol], d
            )
            u_fol, _ = follower_inputs(mine[:, fol], ref, law, d)
            inputs[:, fol] = np.where(able, u_fol, 0.0)
            who = fol[able]
            acting[who] = True
            est_frame[:, who] = ref.frames[:, able]
            est_ref[who] = ref.points[able]
        if has_pose[lead]:
            inputs[:, lead] = path(mine[:, lead], t)
            acting[lead] = True
        inputs = np.minimum(np.maximum(inputs, low), high)
        if has_pose[lead]:
            est_frame[:, lead] = (mine[2, lead], inputs[0, lead], inputs[1, lead])
            est_ref[lead] = mine[:2, lead]
        est_stamp[acting] = t
        out_inputs[k] = inputs
        cmd = inputs

        # What each robot publishes at tick k (a robot that braked: its last estimate; its
        # pose as it believes it, or its start pose without one).
        if by_reference:
            point, vel = est_ref, slot_velocity(est_frame, slots, d)
        else:
            shown = np.where(has_pose, mine, start)
            point, vel = shown[:2].T, point_velocity(shown[2], inputs[0], inputs[1], d).T
        _publish(pub[(k + 1) % ring], est_stamp, point, vel, est_frame, slots)

        # The plant: the newest command it holds, unless older than max_age.
        got = links.command[:, k]
        held = np.maximum(got, 0)
        fresh = (got >= 0) & (t - times[held] <= max_age)
        applied = np.where(fresh, out_inputs[held, :, robots].T, 0.0)
        applied = np.minimum(np.maximum(applied, low), high)
        for _ in range(scenario.substeps):
            poses = rk4_step(poses, applied, d, scenario.physics_dt)
    return times, out_poses, out_inputs


MAX_LINK_TICKS = 250_000_000
"""Most link-ticks (links x ticks) the network model decides in advance: it keeps 4 bytes
of each (1 GB here). The scenario bounds allow far more for a dense graph (1,000 robots
that all hear each other for 5,000 ticks: 5 x 10^9); such a file is refused."""


def _run_network(scenario: Scenario, load: dict[str, int] | None = None) -> Trajectory:
    """The network model (:func:`_run_network_numpy`'s rules), on the compiled kernel
    (:func:`_run_network_kernel`, a test holds the two to 1e-12) unless
    ``GCF_MESH_JIT=0`` (:func:`jit_enabled`). ``load``, if given, is filled with the
    receivers' queue counts (:func:`_link_schedules`).

    Raises
    ------
    ScenarioError
        If the run has more than :data:`MAX_LINK_TICKS` link-ticks (naming ``network``).
    """
    n = len(scenario.robots)
    links = 2 * n + int(
        np.count_nonzero(
            np.delete(scenario.adjacency, scenario.index(scenario.path_leader), axis=0)
        )
    )
    ticks = scenario.steps + 1
    if links * ticks > MAX_LINK_TICKS:
        raise ScenarioError(
            scenario.source,
            "network",
            f"gcf-mesh sim decides every emulated link in advance: {links} links x {ticks} "
            f"ticks is more than {MAX_LINK_TICKS:,} (shorten time.duration, or run it with "
            "`gcf-mesh up`)",
        )
    if jit_enabled():
        return _run_network_kernel(scenario, load)
    return _run_network_numpy(scenario, load)


JIT_ENV = "GCF_MESH_JIT"
"""The environment variable that switches the compiled kernel off: with ``GCF_MESH_JIT=0``
``sim`` runs its references, :func:`_run_ideal` on an ideal network and
:func:`_run_network_numpy` on an emulated one, to check a result against them."""


def jit_enabled() -> bool:
    """Whether ``sim`` runs the compiled kernel (:mod:`gcf_mesh.laws.gcf.kernel`): unless
    :data:`JIT_ENV` is ``0`` (or ``false``, ``no``, ``off``)."""
    return os.environ.get(JIT_ENV, "1").strip().lower() not in {"0", "false", "no", "off"}


def _run_network_kernel(scenario: Scenario, load: dict[str, int] | None = None) -> Trajectory:
    """:func:`_run_network_numpy` on the compiled kernel (:func:`~gcf_mesh.laws.gcf.kernel.
    follower_ticks`): the path leader first, in floats (:func:`_leader_run`), then every
    follower's every tick compiled (a test holds the two to 1e-12).

    On an ideal network nothing is decided in advance (every message is usable as soon as
    the lockstep rules allow: a pose and a command within their tick, a state the tick
    after): the run is :func:`_run_ideal`'s, to rounding (a test holds the two to 1e-12),
    without its per-tick numpy calls and without keeping anything per link and tick."""
    from gcf_mesh.laws.gcf.kernel import follower_ticks  # numba: imported when first used

    n = len(scenario.robots)
    dt, max_age = scenario.dt, scenario.max_age
    lead = scenario.index(scenario.path_leader)
    fol = np.array([i for i in range(n) if i != lead], dtype=np.intp)
    gains = _gains(scenario)
    gcf = gains.law == "gcf"
    _scalar_law(scenario)  # the reference's checks of the gains
    ticks = scenario.steps + 1
    times: FloatArray = dt * np.arange(ticks, dtype=float)
    ideal = scenario.network.ideal
    links = _ideal_links(scenario, fol) if ideal else _link_schedules(scenario, fol, ticks, load)
    # The slots in force at each tick, as an index into a table of the run's formations.
    table = [scenario.slot_array()]
    phase = np.zeros(ticks, dtype=np.int64)
    for k, p in formations_in_force(scenario)[1:]:
        if k < ticks:
            table.append(p.slot_array())
            phase[k:] = len(table) - 1
    slot_table = np.stack(table)
    v_max = np.array([float(r.v_max) for r in scenario.robots])
    w_max = np.array([float(r.omega_max) for r in scenario.robots])
    start = scenario.start_poses().T.copy()
    out_poses = np.empty((ticks, n, 3))
    out_inputs = np.empty((ticks, n, 2))
    window = _fresh_window(dt, max_age)
    lead_pub = _leader(scenario, links, times, slot_table, phase, window, out_poses, out_inputs)
    follower_ticks(
        times,
        start,
        slot_table,
        phase,
        v_max,
        w_max,
        fol.astype(np.int64),
        np.append(links.starts, links.sender.size).astype(np.int64),
        links.sender.astype(np.int64),
        links.weight,
        ideal,
        links.pose,
        links.command,
        links.state,
        lead,
        lead_pub,
        np.array(
            [
                scenario.d,
                max_age,
                gains.k_x,
                gains.k_y,
                gains.k_theta,
                gains.k_a,
                gains.k_b / gains.k_a if gcf else 0.0,
                scenario.physics_dt,
                dt,
            ]
        ),
        gcf,
        gains.consensus == "reference",
        window,
        scenario.substeps,
        out_poses,
        out_inputs,
    )
    return times, out_poses.transpose(0, 2, 1).copy(), out_inputs.transpose(0, 2, 1).copy()


def _ideal_links(scenario: Scenario, fol: NDArray[np.intp]) -> _Links:
    """The followers' graph of :func:`_link_schedules` on an ideal network, deciding nothing:
    its per-tick arrays are empty (``(N, 0)``, ``(E, 0)``), the kernel knowing what every
    receiver holds (a pose and a command of their tick, a state of the tick before)."""
    adjacency = scenario.adjacency[fol]
    rows, senders = np.nonzero(adjacency)  # row-major: grouped by follower, in order
    if fol.size and not np.all(adjacency.any(axis=1)):
        silent = fol[~adjacency.any(axis=1)][0]
        raise ValueError(f"robot {scenario.ids[silent]} hears nobody")
    n = len(scenario.robots)
    return _Links(
        pose=np.empty((n, 0), dtype=np.int32),
        command=np.empty((n, 0), dtype=np.int32),
        state=np.empty((rows.size, 0), dtype=np.int32),
        receiver=rows.astype(np.intp),
        sender=senders.astype(np.intp),
        weight=adjacency[rows, senders].astype(float),
        starts=np.searchsorted(rows, np.arange(fol.size)).astype(np.intp),
    )


def _leader(
    scenario: Scenario,
    links: _Links,
    times: FloatArray,
    slot_table: FloatArray,
    phase: NDArray[np.int64],
    window: int,
    out_poses: FloatArray,
    out_inputs: FloatArray,
) -> FloatArray:
    """The path leader's run (:func:`_leader_run`'s), compiled for a path law of constant
    inputs (``circle``, ``line``: :func:`~gcf_mesh.laws.gcf.kernel.leader_ticks`), in
    Python floats for a law with state (``goal``, ``waypoints``)."""
    path = scenario.path
    ideal = scenario.network.ideal
    lead = scenario.index(scenario.path_leader)
    if not isinstance(path, CirclePath | LinePath):
        every = list(range(times.size))
        return _leader_run(
            scenario,
            every if ideal else links.pose[lead].tolist(),
            every if ideal else links.command[lead].tolist(),
            times,
            slot_table,
            phase,
            window,
            out_poses,
            out_inputs,
        )
    from gcf_mesh.laws.gcf.kernel import leader_ticks

    robot = scenario.robots[lead]
    poses, inputs = np.empty((times.size, 3)), np.empty((times.size, 2))
    pub = np.empty((times.size + 1, _STATE_FIELDS))
    none = np.empty(0, dtype=np.int32)
    leader_ticks(
        times,
        scenario.start_poses()[:, lead].copy(),
        np.ascontiguousarray(slot_table[:, lead]),
        phase,
        ideal,
        none if ideal else links.pose[lead],
        none if ideal else links.command[lead],
        np.array([path.v, path.omega if isinstance(path, CirclePath) else 0.0], dtype=float),
        np.array([robot.v_max, robot.omega_max], dtype=float),
        np.array([scenario.d, scenario.max_age, scenario.physics_dt, scenario.dt]),
        _gains(scenario).consensus == "reference",
        window,
        scenario.substeps,
        poses,
        inputs,
        pub,
    )
    out_poses[:, lead] = poses
    out_inputs[:, lead] = inputs
    return pub


def _leader_run(
    scenario: Scenario,
    pose_got: list[int],
    command_got: list[int],
    times: FloatArray,
    slot_table: FloatArray,
    phase: NDArray[np.int64],
    window: int,
    out_poses: FloatArray,
    out_inputs: FloatArray,
) -> FloatArray:
    """The path leader's run in the network model, in floats, with the arithmetic of
    :mod:`gcf_mesh.core.scalar` (it hears nobody: its run depends on its own links and path
    law alone). ``pose_got`` and ``command_got`` ``(T,)``: the newest pose it holds from the
    plant, and command the plant holds from it, at each tick (the tick sent, -1: none).

    Writes its column of ``out_poses`` ``(T, N, 3)`` and ``out_inputs`` ``(T, N, 2)`` and
    returns what it published ``(T + 1, _STATE_FIELDS)`` (row 0: its start announcement,
    row ``k + 1``: at tick ``k``)."""
    lead = scenario.index(scenario.path_leader)
    d, max_age = scenario.d, scenario.max_age
    by_reference = _gains(scenario).consensus == "reference"
    path = build_leader_law(scenario)
    v_max = float(scenario.robots[lead].v_max)
    w_max = float(scenario.robots[lead].omega_max)
    clip, rk4_pose = scalar.clip, scalar.rk4_pose
    physics_dt, substeps = scenario.physics_dt, scenario.substeps
    sin, cos = math.sin, math.cos
    slot_rows = slot_table[:, lead].tolist()
    phases = phase.tolist()
    at = times.tolist()
    ticks = len(at)
    x0, y0, th0 = scenario.start_poses()[:, lead].tolist()
    start = (x0, y0, th0)
    sx0, sy0 = slot_rows[0]
    pub = [(-scenario.dt, x0, y0, 0.0, 0.0, th0, 0.0, 0.0, sx0, sy0)]
    poses: list[tuple[float, float, float]] = []
    inputs: list[tuple[float, float]] = []
    pose: tuple[float, float, float] = start
    cmd = (0.0, 0.0)
    for k in range(ticks):
        t = at[k]
        poses.append(pose)
        own_x, own_y = slot_rows[phases[k]]
        mine: tuple[float, float, float] | None = None
        got = pose_got[k]
        if got >= 0 and k - got < window and (age := t - at[got]) <= max_age:
            seen = poses[got]
            mine = rk4_pose(*seen, *cmd, d, age) if age > 0 else seen
        if mine is not None:  # its path law; it publishes its own heading and command
            v, w_ = path(mine, t)
            v, w_ = clip(float(v), v_max), clip(float(w_), w_max)
            x, y, th = mine
            c, s_ = cos(th), sin(th)
            dw = d * w_
            vx, vy = v * c - dw * s_, v * s_ + dw * c
            if by_reference:  # scalar.slot_velocity of the frame (th, v, w_)
                vx, vy = (
                    vx - w_ * (s_ * own_x + c * own_y),
                    vy + w_ * (c * own_x - s_ * own_y),
                )
            pub.append((t, x, y, vx, vy, th, v, w_, own_x, own_y))
        else:  # it brakes and republishes its last estimate (see the kernel)
            v = w_ = 0.0
            stamp, px, py, vx, vy, theta, speed, turn, sx, sy = pub[-1]
            if by_reference:
                if own_x != sx or own_y != sy:
                    c, s_ = cos(theta), sin(theta)  # scalar.slot_velocity
                    dw = d * turn
                    vx = (speed * c - dw * s_) - turn * (s_ * own_x + c * own_y)
                    vy = (speed * s_ + dw * c) + turn * (c * own_x - s_ * own_y)
            else:  # its start pose (it has none), at rest
                px, py, th = start
                vx, vy = scalar.point_velocity(th, 0.0, 0.0, d)
            pub.append((stamp, px, py, vx, vy, theta, speed, turn, own_x, own_y))
        inputs.append((v, w_))
        cmd = (v, w_)
        # The plant: the newest command it holds, unless older than max_age.
        got = command_got[k]
        v = w_ = 0.0
        if got >= 0 and k - got < window and t - at[got] <= max_age:
            v, w_ = inputs[got]
        v, w_ = clip(v, v_max), clip(w_, w_max)
        for _ in range(substeps):
            pose = rk4_pose(*pose, v, w_, d, physics_dt)
    out_poses[:, lead] = poses
    out_inputs[:, lead] = inputs
    return np.array(pub)


def _fresh_window(dt: float, max_age: float) -> int:
    """Ticks ``w`` such that nothing sent ``w`` or more ticks ago can be fresh at a receiver
    (its age at least ``w dt > max_age``, a tick of margin for rounding)."""
    return math.floor(max_age / dt) + 2


def _scalar_law(scenario: Scenario) -> scalar.ScalarLaw:
    """The scalar twin of :func:`build_tracking_law`."""
    c = _gains(scenario)
    if c.law == "gcf":
        return scalar.scalar_gcf_law(c.k_x, c.k_y, c.k_theta, c.k_a, c.k_b, scenario.d)
    return scalar.scalar_kanayama_law(c.k_x, c.k_y, c.k_theta)


_STATE_FIELDS = 10
"""A published state as the simulator keeps it: ``stamp [s], point (x, y) [m], its velocity
(vx, vy) [m/s], frame (theta_F, v_F, omega_F), slot (x, y) [m]``."""


def _publish(
    row: FloatArray,
    stamp: FloatArray,
    point: FloatArray,
    vel: FloatArray,
    frame: FloatArray,
    slots: FloatArray,
) -> None:
    """Write every robot's state into ``row`` ``(N, _STATE_FIELDS)``: ``stamp`` ``(N,)``,
    ``point`` and ``vel`` ``(N, 2)``, ``frame`` ``(3, N)``, ``slots`` ``(N, 2)``."""
    row[:, 0] = stamp
    row[:, 1:3] = point
    row[:, 3:5] = vel
    row[:, 5:8] = frame.T
    row[:, 8:10] = slots


@dataclass(frozen=True)
class _Links:
    """Every emulated link of a run, decided in advance (:mod:`gcf_mesh.netem.schedule`):
    the newest message each receiver holds at each tick (the tick it was sent; -1: none).

    ``pose`` ``(N, T)``: robot ``i``'s from the plant; ``command`` ``(N, T)``: the plant's
    from robot ``i``; ``state`` ``(E, T)``: per edge ``e`` of the followers' graph, follower
    ``fol[receiver[e]]``'s from robot ``sender[e]`` (indices), of weight ``weight[e]``; the
    edges are grouped by follower, ``starts`` ``(M,)`` each one's first."""

    pose: NDArray[np.int32]
    command: NDArray[np.int32]
    state: NDArray[np.int32]
    receiver: NDArray[np.intp]
    sender: NDArray[np.intp]
    weight: FloatArray
    starts: NDArray[np.intp]


_LINK_BATCH = 256
"""Links decided together (their draws, arrivals and newest messages in one set of array
operations), so that the arrays in between stay small whatever the team."""


def _link_schedules(
    scenario: Scenario, fol: NDArray[np.intp], ticks: int, load: dict[str, int] | None = None
) -> _Links:
    """Decide every emulated link of ``scenario`` for ``ticks`` ticks: the plant's link to
    every robot, every robot's to the plant, every in-edge of every follower.

    With a receive capacity (``network.receiver``) each follower's in-edges are decided
    together and its queue serves them (:func:`_served_arrivals`); ``load``, if given, gets
    the counts over the run: ``arrived`` (states the links delivered to a receiver and it
    served within the run), ``queued`` (of those, delayed by its queue), ``late`` (of
    those, delayed by it past the tick the link alone would make them usable), ``dropped``
    (dropped by its full queue)."""
    net, seed, dt, ids = scenario.network, scenario.seed, scenario.dt, scenario.ids
    ends: list[tuple[int | str, int | str]] = [(PLANT, rid) for rid in ids]
    ends += [(rid, PLANT) for rid in ids]
    receiver_rows: list[int] = []
    sender: list[int] = []
    weight: list[float] = []
    adjacency = scenario.adjacency
    for row, i in enumerate(fol):
        neighbours = np.flatnonzero(adjacency[i])
        if neighbours.size == 0:  # the spanning-tree check rules it out; the sums need one
            raise ValueError(f"robot {ids[i]} hears nobody")
        for j in neighbours:
            receiver_rows.append(row)
            sender.append(int(j))
            weight.append(float(adjacency[i, j]))
            ends.append((ids[j], ids[i]))
    # Poses and commands are usable within the tick they were sent; states a tick later.
    min_ticks = np.ones((len(ends), 1), dtype=np.int64)
    min_ticks[: 2 * len(ids)] = 0
    # 4 bytes per link and tick are kept; the decisions are made a batch of links at a time.
    newest = np.empty((len(ends), ticks), dtype=np.int32)
    queued = net.receiver is not None or bool(net.receivers)
    # Batches of links decided together: with a receive capacity, every follower's in-edges
    # in one (its queue serves them all).
    bounds = list(range(0, len(ends), _LINK_BATCH))
    if queued:
        plant = 2 * len(ids)
        bounds = [b for b in bounds if b < plant]
        bounds += (plant + np.searchsorted(receiver_rows, np.arange(fol.size))).tolist()
    counts = {"arrived": 0, "queued": 0, "late": 0, "dropped": 0}
    compiled = jit_enabled()
    for first, last in zip(bounds, [*bounds[1:], len(ends)], strict=True):
        batch = ends[first:last]
        rows = slice(first, last)
        keys = [link_seed(seed, link_name(source, target)) for source, target in batch]
        receiver = net.receiver_of(int(batch[0][1])) if queued and first >= 2 * len(ids) else None
        if compiled:  # the same draws, compiled (netem.streams; tests hold them equal)
            from gcf_mesh.netem.streams import link_draws, link_newest

            configs = [net.link(*end) for end in batch]
            if receiver is None:  # the newest held, in one pass a link
                newest[rows] = link_newest(configs, keys, ticks, dt, min_ticks[rows, 0])
                continue
            delivered, delay = link_draws(configs, keys, ticks)
        else:
            delivered = np.empty((len(batch), ticks), dtype=bool)
            delay = np.empty((len(batch), ticks))
            for n, (source, target) in enumerate(batch):
                delivered[n], delay[n] = link_decisions(
                    net.link(source, target), seed, link_name(source, target), ticks
                )
        arrivals = lockstep_arrivals(delivered, delay, dt, min_ticks[rows])
        if receiver is not None:
            senders = np.array([source for source, _ in batch], dtype=np.int64)
            arrivals = _served_arrivals(receiver, arrivals, delay, senders, keys, dt, counts)
        newest[rows] = newest_usable(arrivals, ticks)
    if load is not None and queued:
        load.update(counts)
    return _Links(
        pose=newest[: len(ids)],
        command=newest[len(ids) : 2 * len(ids)],
        state=newest[2 * len(ids) :],
        receiver=np.array(receiver_rows, dtype=np.intp),
        sender=np.array(sender, dtype=np.intp),
        weight=np.array(weight, dtype=float),
        starts=np.searchsorted(receiver_rows, np.arange(fol.size)).astype(np.intp),
    )


def _served_arrivals(
    config: ReceiverConfig,
    arrivals: NDArray[np.int64],
    delay: FloatArray,
    senders: NDArray[np.int64],
    keys: list[int],
    dt: float,
    counts: dict[str, int],
) -> NDArray[np.int64]:
    """One receiver's in-edges after its queue: the tick each state becomes usable
    (:data:`~gcf_mesh.netem.schedule.NEVER` if lost or dropped).

    Every state the links delivered reaches the receiver at ``m dt + D`` (sent at tick
    ``m``, delayed ``D``) and is served in the order of
    :class:`~gcf_mesh.nodes.runtime.Receiver`'s lockstep rule: by the tick the link alone
    would make it usable, then that time, then its seeded rank
    (:func:`~gcf_mesh.netem.schedule.tie_ranks`), the sender's id, the tick; a wait ``W`` makes it
    usable from tick ``m + max(1, ceil((D + W) / dt))``. ``counts`` adds what the receiver
    served before the run's last tick (the runtime serves nothing later).

    Parameters
    ----------
    config : ReceiverConfig
        The receiver's capacity and queue.
    arrivals : ndarray of int, shape (E, T)
        :func:`~gcf_mesh.netem.schedule.lockstep_arrivals` of its ``E`` in-edges.
    delay : ndarray of float, shape (E, T)
        Their links' delays [s].
    senders : ndarray of int, shape (E,)
        The senders' robot ids.
    keys : list of int
        Each edge's :func:`~gcf_mesh.netem.link_seed`.
    dt : float
        Control period [s].
    counts : dict
        ``arrived``, ``queued``, ``late``, ``dropped``, added to.

    Returns
    -------
    ndarray of int, shape (E, T)
    """
    edges, ticks = arrivals.shape
    edge, sent = np.nonzero(arrivals != NEVER)
    usable = arrivals[edge, sent]
    delays = delay[edge, sent]
    reach = sent * dt + delays  # as the runtime computes `tick * dt + delay`
    every = np.arange(ticks, dtype=np.int64)
    ranks = np.stack([tie_ranks(key, every) for key in keys])[edge, sent]
    order = np.lexsort((sent, senders[edge], ranks, reach, usable))
    edge, sent, usable, delays = edge[order], sent[order], usable[order], delays[order]
    waits = queue_waits(config, reach[order].tolist())
    dropped = np.array([w is None for w in waits], dtype=bool)
    wait = np.array([0.0 if w is None else w for w in waits])
    lag = np.maximum(np.ceil((delays + wait) / dt - TICK_EPSILON), 1).astype(np.int64)
    out = np.full((edges, ticks), NEVER, dtype=np.int64)
    out[edge, sent] = np.where(dropped, NEVER, sent + lag)
    within = usable < ticks
    counts["arrived"] += int(np.count_nonzero(within))
    counts["queued"] += int(np.count_nonzero(within & ~dropped & (wait > 0.0)))
    counts["late"] += int(np.count_nonzero(within & ~dropped & (sent + lag > usable)))
    counts["dropped"] += int(np.count_nonzero(within & dropped))
    return out


def measure(
    scenario: Scenario, times: FloatArray, poses: FloatArray, inputs: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``e_f`` ``(T, M)``, Lyapunov ``V`` (Eq. 29) ``(T, M)`` and true slot points
    ``(T, M, 2)`` of a run given its ``poses`` ``(T, 3, N)`` and ``inputs`` ``(T, 2, N)``."""
    return measure_slots(scenario, times, poses, inputs, paper_lyapunov(scenario))


def measure_compiled(
    scenario: Scenario, times: FloatArray, poses: FloatArray, inputs: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`measure` on the compiled kernel (:func:`~gcf_mesh.laws.gcf.kernel.
    measure_ticks`; a test holds the two to 1e-12)."""
    from gcf_mesh.laws.gcf.kernel import measure_ticks

    c = _gains(scenario)
    lead = scenario.index(scenario.path_leader)
    fol = followers_of(scenario)
    ticks, m = times.size, fol.size
    e_f, value, points = np.empty((ticks, m)), np.empty((ticks, m)), np.empty((ticks, m, 2))
    measure_ticks(
        np.ascontiguousarray(times, dtype=float),
        np.ascontiguousarray(poses, dtype=float),
        np.ascontiguousarray(inputs, dtype=float),
        lead,
        fol.astype(np.int64),
        scenario.slot_array()[fol],
        np.array([scenario.d, c.k_theta, c.k_y]),
        e_f,
        value,
        points,
    )
    return e_f, value, points


_WARM_UP = """
name: kernel-warm-up
time: {dt: 0.05, duration: 0.2}
convergence: {tolerance: 0.1}
robots:
  - {id: 1, pose: [0.0, 0.0, 0.0]}
  - {id: 2, pose: [-1.0, 0.5, 0.0]}
groups:
  - {name: g, leader: 1, members: [1, 2], formation: {shape: wedge, spacing: 1.0}}
leader: {id: 1, path: {type: circle, v: 0.5, omega: 0.1}}
controller: {law: gcf}
network:
  default: {latency: 0.05, jitter: 0.01, loss: 0.1}
  receiver: {capacity: 100, queue: 2}
"""
"""A run of two robots for 0.2 s whose simulations call every compiled kernel."""


def prepare_kernels() -> None:
    """Compile every compiled kernel ``sim`` runs, or load it from numba's cache, in this
    process (nothing with ``GCF_MESH_JIT=0``): what a sweep's embedded Dask cluster calls
    before starting its workers, so that on a machine whose cache is empty one process
    compiles (about 14 s here) and the workers load, rather than every worker compiling at
    once."""
    if not jit_enabled():
        return
    from gcf_mesh.laws import parse_formation

    spec = parse_formation(_WARM_UP, "<kernel warm-up>")
    simulate(spec)  # the network model, a receive capacity: every kernel
    simulate(replace(spec, network=NetworkSpec(LinkConfig(), {})))  # the ideal network
