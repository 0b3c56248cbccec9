# yaml-language-server: $schema=../gcf_mesh/schemas/scenario.schema.json
# Issue 13: formation switching on a schedule. Nine robots in three wedges, group leaders
# abreast (fig12_grouped.yaml's team), drive straight; at t = 15 s the team closes into one
# column (each group a column, the groups one behind another: a corridor), at t = 30 s it
# opens into the wedges again. Slots are re-assigned by travel at each switch (README,
# "Scenario files", schedule).
name: switch-wedge-column
description: Three wedges abreast, a single column from 15 s, wedges again from 30 s.
seed: 13
time:
  dt: 0.05          # s, control period (20 Hz)
  physics_dt: 0.05  # s, RK4 step of the kinematics
  duration: 45.0    # s
convergence:
  tolerance: 0.1    # m, |e_f| of every follower (Eq. 32)
d: 0.01             # m, axle offset (Sec. 4.1)
robot_defaults:
  v_max: 2.0        # m/s, followers (the paper limits only the leader)
  omega_max: 2.0    # rad/s
robots:
  - {id: 1, pose: [0.0, 0.0, 0.0], v_max: 1.0, omega_max: 0.2}   # path leader, Sec. 4.1 limits
  - {id: 2, pose: [-2.0, 5.0, 0.3]}
  - {id: 3, pose: [-1.0, -6.0, -0.4]}
  - {id: 4, pose: [-5.0, 2.0, 0.0]}
  - {id: 5, pose: [-6.0, -1.0, 0.6]}
  - {id: 6, pose: [-3.0, 7.0, -0.5]}
  - {id: 7, pose: [-7.0, 4.0, 0.2]}
  - {id: 8, pose: [-4.0, -8.0, 0.9]}
  - {id: 9, pose: [-8.0, -5.0, -0.2]}
groups:
  - {name: a, leader: 1, members: [1, 4, 5], formation: {shape: wedge, spacing: 1.5}}
  - {name: b, leader: 2, members: [2, 6, 7], formation: {shape: wedge, spacing: 1.5}}
  - {name: c, leader: 3, members: [3, 8, 9], formation: {shape: wedge, spacing: 1.5}}
leaders_formation: {shape: line, spacing: 4.0, members: [2, 3]}   # group leaders abreast
schedule:           # {t [s], group (or leaders: the leaders' formation), formation}
  - {t: 15.0, group: a, formation: {shape: column, spacing: 1.5}}
  - {t: 15.0, group: b, formation: {shape: column, spacing: 1.5}}
  - {t: 15.0, group: c, formation: {shape: column, spacing: 1.5}}
  - {t: 15.0, group: leaders, formation: {shape: column, spacing: 4.5}}   # one file, 1.5 m apart
  - {t: 30.0, group: a, formation: {shape: wedge, spacing: 1.5}}
  - {t: 30.0, group: b, formation: {shape: wedge, spacing: 1.5}}
  - {t: 30.0, group: c, formation: {shape: wedge, spacing: 1.5}}
  - {t: 30.0, group: leaders, formation: {shape: line, spacing: 4.0}}
leader:
  id: 1
  path: {type: line, v: 1.0}
topology:
  mode: grouped
controller:
  law: gcf
  gains: {k_x: 1.5, k_y: 2.0, k_theta: 0.5, k_a: 0.5, k_b: 0.5}
  max_age: 0.5      # s, neighbour states older than this are not used
