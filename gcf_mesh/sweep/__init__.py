"""``gcf-mesh sweep``: Monte-Carlo studies of convergence, run in parallel on Dask.

A study is a grid of *points* (law x topology x robot count x link latency x loss, with a
start-pose mode and a runtime) and, at every point, one *run* per seed. Each run is one
row of ``runs.csv``, written as soon as it is done, so a study interrupted (Ctrl-C, a lost
cluster) resumes where it stopped: a run whose key (:data:`KEY_FIELDS`) is already in the
file is not run again. ``summary.csv`` holds one row per point (:func:`summarise`) and the
heatmaps show each point's mean convergence time with its 95 % interval.

Runs execute on Dask workers (:func:`execute`): an embedded
:class:`distributed.LocalCluster` of worker processes, or an existing cluster's scheduler.
``sim`` runs the law's in-process simulator exactly as ``gcf-mesh sim`` does; ``up`` runs
``gcf-mesh up --clock lockstep`` as a subprocess of the worker, so every robot is its own
process and no Zenoh session is ever opened in a worker (zenoh-python: a process with an open
session does not exit, and nothing may fork after one).

With ``--robots``, scenarios are generated (:mod:`gcf_mesh.generate`: groups of five)
instead of read from the file. A law point of a formation file runs that law
(:func:`gcf_mesh.laws.set_law`); a PFC file runs as law ``pfc`` (its own ring topology).

The package: :mod:`~gcf_mesh.sweep.tasks` (the grid, its keys and columns),
:mod:`~gcf_mesh.sweep.worker` (one run on a worker), :mod:`~gcf_mesh.sweep.store` (the
study's folder), :mod:`~gcf_mesh.sweep.cluster` (Dask, and the study's loop) and
:mod:`~gcf_mesh.sweep.stats` (statistics, tables, heatmaps).
"""

from __future__ import annotations

from gcf_mesh.sweep.cluster import POLL, dask_client, prepare_laws, run_study
from gcf_mesh.sweep.stats import summarise, write_heatmaps, write_summary
from gcf_mesh.sweep.store import pending, read_runs
from gcf_mesh.sweep.tasks import (
    CONNECT_TIMEOUT,
    KEY_FIELDS,
    POINT_FIELDS,
    RUN_FIELDS,
    RUNS_CSV,
    STUDY_JSON,
    SUMMARY_CSV,
    SUMMARY_FIELDS,
    TOPOLOGY_PARAMETER,
    UP_TIMEOUT,
    ClusterError,
    RunKey,
    StudyError,
    Task,
    Topology,
    default_topology,
    file_topology,
    parse_topologies,
    run_text,
    study_tasks,
    topology_problem,
)
from gcf_mesh.sweep.worker import execute, worker_version

__all__ = [
    "CONNECT_TIMEOUT",
    "KEY_FIELDS",
    "POINT_FIELDS",
    "POLL",
    "RUNS_CSV",
    "RUN_FIELDS",
    "STUDY_JSON",
    "SUMMARY_CSV",
    "SUMMARY_FIELDS",
    "TOPOLOGY_PARAMETER",
    "UP_TIMEOUT",
    "ClusterError",
    "RunKey",
    "StudyError",
    "Task",
    "Topology",
    "dask_client",
    "default_topology",
    "execute",
    "file_topology",
    "parse_topologies",
    "pending",
    "prepare_laws",
    "read_runs",
    "run_study",
    "run_text",
    "study_tasks",
    "summarise",
    "topology_problem",
    "worker_version",
    "write_heatmaps",
    "write_summary",
]
