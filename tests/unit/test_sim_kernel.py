"""The network model's compiled kernel (:mod:`gcf_mesh.laws.gcf.kernel`) equals the numpy
reference (:func:`~gcf_mesh.laws.gcf.simulate._run_network_numpy`) to 1e-12 at every tick,
poses and inputs, braking in the same places: on every topology ``sim`` emulates a network
for, with per-link overrides, a receive capacity, both laws and both consensus modes, a
stateful path law, and at the edges (one follower, a follower that never hears anyone,
inputs at their limits). And ``GCF_MESH_JIT=0`` runs the reference instead."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
import yaml

from gcf_mesh.generate import generated_yaml
from gcf_mesh.laws import load_scenario, parse_scenario
from gcf_mesh.laws.gcf import simulate as gcf_sim
from gcf_mesh.netem import LinkConfig, ReceiverConfig
from gcf_mesh.scenario import PLANT, NetworkSpec, Scenario
from tests.unit.test_sim_network import (
    BURST,
    CONFIGS,
    FIG8,
    LOSSY,
    NETWORKS,
    _fig8_switching,
    _with,
)

TOL = 1e-12


def _assert_kernel_equals_reference(s: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's run of ``s`` against the reference's, tick by tick; the kernel's poses
    ``(T, 3, N)`` and inputs ``(T, 2, N)``."""
    ref_times, ref_poses, ref_inputs = gcf_sim._run_network_numpy(s)
    times, poses, inputs = gcf_sim._run_network_kernel(s)
    assert np.array_equal(times, ref_times)
    assert poses.shape == ref_poses.shape and inputs.shape == ref_inputs.shape
    for k in range(times.size):
        assert np.allclose(poses[k], ref_poses[k], atol=TOL, rtol=0.0), k
        assert np.allclose(inputs[k], ref_inputs[k], atol=TOL, rtol=0.0), k
    # Braking is decided the same way (exact zeros in the same places).
    assert np.array_equal(inputs == 0.0, ref_inputs == 0.0)
    return poses, inputs


def _generated(n: int, mode: str, duration: float = 6.0, **changes: Any) -> Scenario:
    """:func:`~gcf_mesh.generate.generated_scenario`'s team of ``n`` with topology ``mode``
    (``k`` 3 for ``nearest``) and top-level sections replaced by ``changes``."""
    text = generated_yaml(n, duration=duration, mode=mode, k=3 if mode == "nearest" else None)
    data = yaml.safe_load(text)
    data.update(changes)
    s = parse_scenario(yaml.safe_dump(data, sort_keys=False), f"<generated {n} {mode}>")
    assert isinstance(s, Scenario)
    return s


@pytest.mark.parametrize(
    ("name", "options", "switching"),
    [
        ("lossy", {}, False),
        ("lossy, bursty, per link", {}, False),
        ("states 2 ticks late", {"consensus": "position"}, False),
        ("lossy", {"law": "kanayama", "consensus": "position"}, False),
        ("lossy", {}, True),
        ("states nearly all lost", {}, True),
        ("states nearly all lost", {"consensus": "position"}, True),
        ("capacity, ideal links", {}, False),
        ("capacity, lossy", {}, False),
    ],
)
def test_the_kernel_equals_the_reference_on_fig8(
    name: str, options: dict[str, str], switching: bool
) -> None:
    base = _fig8_switching() if switching else load_scenario(FIG8)
    s = _with(base, NETWORKS[name], **options)  # type: ignore[arg-type]
    _assert_kernel_equals_reference(s)


@pytest.mark.parametrize("mode", ["grouped", "flat", "star", "nearest"])
def test_the_kernel_equals_the_reference_on_every_fixed_topology(mode: str) -> None:
    s = _generated(12, mode)
    assert s.topology_mode == mode
    lossy = NetworkSpec(LinkConfig(latency=0.05, jitter=0.02, loss=0.15, burst=BURST), {})
    _assert_kernel_equals_reference(dataclasses.replace(s, network=lossy, seed=5))
    # With a receive capacity every follower's queue drops and delays (a complete graph of
    # 12 at 20 Hz is 220 states a second for each).
    queued = dataclasses.replace(lossy, receiver=ReceiverConfig(120.0, 2))
    load: dict[str, int] = {}
    gcf_sim._run_network_kernel(dataclasses.replace(s, network=queued, seed=5), load)
    if mode in ("flat", "nearest", "grouped"):
        assert load["queued"] > 0, load
    _assert_kernel_equals_reference(dataclasses.replace(s, network=queued, seed=5))


def test_the_kernel_equals_the_reference_on_the_ideal_network_and_the_ideal_simulator() -> None:
    s = load_scenario(FIG8)
    assert isinstance(s, Scenario) and s.network.ideal
    poses, inputs = _assert_kernel_equals_reference(s)
    _, ideal_poses, ideal_inputs, _ = gcf_sim._run_ideal(s)
    assert np.allclose(poses, ideal_poses, atol=TOL, rtol=0.0)
    assert np.allclose(inputs, ideal_inputs, atol=TOL, rtol=0.0)


def test_the_kernel_runs_a_stateful_path_law_as_the_reference() -> None:
    """Fig. 10's leader drives to a goal (a waypoint law: its state is which target is
    current), its pose late on its plant link: the leader's run in floats
    (:func:`~gcf_mesh.laws.gcf.simulate._leader_run`) equals the reference's."""
    base = load_scenario(CONFIGS / "fig10_rectangle.yaml")
    assert isinstance(base, Scenario)
    lead = base.path_leader
    net = NetworkSpec(LOSSY, {(PLANT, lead): LinkConfig(latency=0.07, jitter=0.05, loss=0.3)})
    _assert_kernel_equals_reference(_with(base, net))
    _assert_kernel_equals_reference(_with(base, net, consensus="position"))


def test_one_follower() -> None:
    s = _generated(2, "grouped")
    assert len(s.robots) == 2
    for net in (NetworkSpec(LOSSY, {}), NetworkSpec(LinkConfig(), {}, ReceiverConfig(10.0, 0))):
        _assert_kernel_equals_reference(dataclasses.replace(s, network=net))


def test_a_follower_that_never_hears_anyone_brakes_as_in_the_reference() -> None:
    s = _generated(7, "grouped")
    deaf = s.ids[3]
    cut = {(j, deaf): LinkConfig(loss=1.0) for j in s.neighbours(deaf)}
    s = dataclasses.replace(s, network=NetworkSpec(LOSSY, cut))  # type: ignore[arg-type]
    poses, inputs = _assert_kernel_equals_reference(s)
    i = s.index(deaf)
    # Its start announcements were fresh while t + dt <= max_age; then it brakes for good
    # and stands still, while the others drive on.
    last_fresh = max(k for k in range(inputs.shape[0]) if k * s.dt + s.dt <= s.max_age)
    assert np.abs(inputs[: last_fresh + 1, :, i]).max() > 0.0
    assert np.all(inputs[last_fresh + 1 :, :, i] == 0.0)
    stopped = poses[last_fresh + 3 :, :, i]
    assert np.allclose(stopped, stopped[0], atol=TOL, rtol=0.0)
    others = [s.index(r) for r in s.ids if r not in (deaf, s.path_leader)]
    assert np.abs(inputs[last_fresh + 1 :, 0, others]).max() > 0.1


def test_inputs_at_their_limits_are_clipped_as_in_the_reference() -> None:
    # Slower than the slots need: saturated on purpose (feasibility: warn).
    s = _generated(6, "flat", robot_defaults={"v_max": 0.4, "omega_max": 0.3}, feasibility="warn")
    s = dataclasses.replace(s, network=NetworkSpec(LOSSY, {}))
    _, inputs = _assert_kernel_equals_reference(s)
    lead = s.index(s.path_leader)
    fol = [i for i in range(len(s.robots)) if i != lead]
    v, w = inputs[:, 0, fol], inputs[:, 1, fol]
    # Saturated exactly at the bounds, both signs of omega, and never beyond.
    assert np.count_nonzero(np.abs(v) == 0.4) > 10 and np.abs(v).max() == 0.4
    assert np.any(w == 0.3) and np.any(w == -0.3) and np.abs(w).max() == 0.3


@pytest.mark.parametrize("value", ["0", "off", "false"])
def test_gcf_mesh_jit_0_runs_the_reference(value: str, monkeypatch: pytest.MonkeyPatch) -> None:
    s = _with(load_scenario(FIG8), NETWORKS["lossy"])  # type: ignore[arg-type]
    ran: list[str] = []
    monkeypatch.setattr(gcf_sim, "_run_network_kernel", lambda *_: ran.append("kernel"))
    monkeypatch.setattr(gcf_sim, "_run_network_numpy", lambda *_: ran.append("numpy"))
    monkeypatch.delenv(gcf_sim.JIT_ENV, raising=False)
    gcf_sim._run_network(s)
    monkeypatch.setenv(gcf_sim.JIT_ENV, "1")
    gcf_sim._run_network(s)
    monkeypatch.setenv(gcf_sim.JIT_ENV, value)
    gcf_sim._run_network(s)
    assert ran == ["kernel", "kernel", "numpy"]


def test_without_anywhere_to_cache_the_kernels_compile_uncached_with_one_warning(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Where numba finds no cache directory it can write (none of ``NUMBA_CACHE_DIR``, the
    package's ``__pycache__``, the user's cache), ``njit(cache=True)`` raises at import;
    :func:`gcf_mesh.compiled.njit` compiles without a cache instead and says so, once."""
    from numba.core import config

    from gcf_mesh import compiled

    # A locator that never locates outside IPython: numba finds nowhere to cache.
    monkeypatch.setattr(config, "CACHE_LOCATOR_CLASSES", "IPythonCacheLocator")
    monkeypatch.setattr(compiled, "_warned", [])

    def twice(x: float) -> float:
        return 2.0 * x

    with pytest.warns(RuntimeWarning, match="NUMBA_CACHE_DIR"):
        fast = compiled.njit(twice)
    assert fast(1.5) == 3.0
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.njit(twice)(2.0) == 4.0  # no second warning


@pytest.mark.parametrize(
    ("name", "options", "switching"),
    [
        ("lossy", {}, True),
        ("states nearly all lost", {"law": "kanayama", "consensus": "position"}, False),
    ],
)
def test_the_compiled_measure_equals_the_reference(
    name: str, options: dict[str, str], switching: bool
) -> None:
    """``e_f``, ``V`` and the true slot points of every follower at every tick (across a
    formation switch: each stretch against its own slots), compiled and in numpy."""
    from gcf_mesh.laws.slots import measure_phases
    from gcf_mesh.scenario import formations_in_force

    base = _fig8_switching() if switching else load_scenario(FIG8)
    s = _with(base, NETWORKS[name], **options)  # type: ignore[arg-type]
    times, poses, inputs = gcf_sim._run_network_kernel(s)
    phases = formations_in_force(s)
    assert len(phases) == (2 if switching else 1)
    ref = measure_phases(phases, times, poses, inputs, gcf_sim.measure)
    got = measure_phases(phases, times, poses, inputs, gcf_sim.measure_compiled)
    for a, b in zip(got, ref, strict=True):
        assert a.shape == b.shape
        assert np.allclose(a, b, atol=TOL, rtol=1e-12)
    flat = _generated(9, "flat")
    times, poses, inputs = gcf_sim._run_network_kernel(flat)
    for a, b in zip(
        gcf_sim.measure_compiled(flat, times, poses, inputs),
        gcf_sim.measure(flat, times, poses, inputs),
        strict=True,
    ):
        assert np.allclose(a, b, atol=TOL, rtol=1e-12)


@pytest.mark.parametrize("consensus", ["reference", "position"])
def test_the_compiled_leader_equals_the_leader_in_floats(consensus: str) -> None:
    """A circle's leader (constant inputs) runs compiled (:func:`~gcf_mesh.laws.gcf.
    kernel.leader_ticks`), a goal's in Python floats (:func:`~gcf_mesh.laws.gcf.simulate.
    _leader_run`): the same run, bit for bit, its pose link losing most poses (it brakes
    and republishes) and its command link late."""
    base = load_scenario(FIG8)
    assert isinstance(base, Scenario)
    lead = base.path_leader
    net = NetworkSpec(
        LOSSY,
        {
            (PLANT, lead): LinkConfig(latency=0.3, jitter=0.3, loss=0.7),
            (lead, PLANT): LinkConfig(latency=0.12, jitter=0.05),
        },
    )
    s = _with(base, net, consensus=consensus)
    i, ticks = s.index(lead), s.steps + 1
    fol = np.array([j for j in range(len(s.robots)) if j != i], dtype=np.intp)
    links = gcf_sim._link_schedules(s, fol, ticks)
    times = s.dt * np.arange(ticks, dtype=float)
    slot_table, phase = s.slot_array()[None], np.zeros(ticks, dtype=np.int64)
    window = gcf_sim._fresh_window(s.dt, s.max_age)
    runs = []
    for compiled in (True, False):
        poses, inputs = np.zeros((ticks, len(s.robots), 3)), np.zeros((ticks, len(s.robots), 2))
        if compiled:
            pub = gcf_sim._leader(s, links, times, slot_table, phase, window, poses, inputs)
        else:
            pose_got, command_got = links.pose[i].tolist(), links.command[i].tolist()
            pub = gcf_sim._leader_run(
                s, pose_got, command_got, times, slot_table, phase, window, poses, inputs
            )
        runs.append((pub, poses[:, i], inputs[:, i]))
    for a, b in zip(*runs, strict=True):
        assert np.array_equal(a, b)
    braked = runs[0][2][:, 0] == 0.0
    assert 5 < np.count_nonzero(braked) < ticks - 5  # it braked, and drove


def test_the_warm_up_compiles_every_kernel_a_simulation_calls() -> None:
    """After :func:`~gcf_mesh.laws.gcf.simulate.prepare_kernels` no simulation compiles
    anything more: the warm-up calls every kernel with the argument types of real runs."""
    from gcf_mesh.laws.gcf import kernel
    from gcf_mesh.netem import streams

    gcf_sim.prepare_kernels()
    kernels = [
        kernel.follower_ticks,
        kernel.leader_ticks,
        kernel.measure_ticks,
        streams._newest,
        streams._draw,
    ]
    compiled = [len(k.signatures) for k in kernels]
    assert all(compiled), compiled
    base = load_scenario(FIG8)
    for s in (
        base,
        _with(base, NETWORKS["lossy"], law="kanayama", consensus="position"),
        _with(_fig8_switching(), NETWORKS["capacity, lossy"]),
    ):
        gcf_sim.simulate(s)  # type: ignore[arg-type]
    assert [len(k.signatures) for k in kernels] == compiled


def test_a_sweep_readies_the_laws_of_its_in_process_runs_only(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from gcf_mesh import sweep
    from gcf_mesh.laws import LAWS

    ran: list[str] = []
    monkeypatch.setattr(gcf_sim, "prepare_kernels", lambda: ran.append("gcf"))
    assert LAWS["gcf"].prepare is not None and LAWS["kanayama"].prepare is not None
    assert LAWS["lpsi"].prepare is None and LAWS["pfc"].prepare is None

    def task(law: str, runtime: str) -> sweep.Task:
        return sweep.Task(sweep.RunKey(law, "grouped", None, 0.0, 0.0, 0, "file", runtime), "")

    sweep.prepare_laws([task("lpsi", "sim"), task("gcf", "up"), task("pfc", "sim")])
    assert ran == []
    sweep.prepare_laws([task("gcf", "sim"), task("gcf", "sim"), task("lpsi", "sim")])
    assert ran == ["gcf"]
    sweep.prepare_laws([task("kanayama", "sim"), task("gcf", "sim")])
    assert ran == ["gcf", "gcf", "gcf"]  # each law readies itself (the same kernels: cheap)


def test_several_physics_steps_a_tick() -> None:
    """The plant integrates a tick in 5 RK4 steps (``physics_dt`` = dt / 5), every robot's
    and the path leader's, on an emulated and on an ideal network."""
    s = _generated(5, "grouped", time={"dt": 0.05, "physics_dt": 0.01, "duration": 4.0})
    assert s.substeps == 5
    _assert_kernel_equals_reference(dataclasses.replace(s, network=NetworkSpec(LOSSY, {})))
    _assert_kernel_equals_reference(s)
