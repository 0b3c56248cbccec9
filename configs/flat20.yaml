# yaml-language-server: $schema=../gcf_mesh/schemas/scenario.schema.json
# Issue 5: grouped vs flat at 20 robots (4 groups of 5). grouped20.yaml and flat20.yaml
# differ only in topology.mode (and name). Gains, limits, tolerance as every case.
name: flat20
description: Twenty robots, four groups of five (wedges), group leaders abreast; flat
  topology.
seed: 20
time: {dt: 0.05, physics_dt: 0.05, duration: 60.0}
convergence: {tolerance: 0.1}
d: 0.01
robot_defaults: {v_max: 2.0, omega_max: 2.0}
robots:
- id: 1
  pose: [0.0, 0.0, 0.0]
  v_max: 1.0
  omega_max: 0.2
- id: 2
  pose: [-8.64, -0.78, -0.76]
- id: 3
  pose: [-5.73, -1.82, -0.86]
- id: 4
  pose: [-10.81, 9.73, 0.39]
- id: 5
  pose: [-6.62, 2.8, -0.46]
- id: 6
  pose: [-8.38, -8.53, -0.89]
- id: 7
  pose: [-2.31, 6.27, -0.99]
- id: 8
  pose: [-8.04, -8.22, -0.06]
- id: 9
  pose: [-4.59, 1.02, -0.73]
- id: 10
  pose: [-3.57, 2.26, -0.07]
- id: 11
  pose: [-8.43, 8.37, -0.83]
- id: 12
  pose: [-10.26, -2.43, -0.48]
- id: 13
  pose: [-4.61, 3.89, 0.41]
- id: 14
  pose: [-2.71, -6.5, 0.49]
- id: 15
  pose: [-9.05, 0.72, -0.56]
- id: 16
  pose: [-2.25, -7.84, -0.14]
- id: 17
  pose: [-4.4, 3.95, -0.81]
- id: 18
  pose: [-0.19, -4.2, -0.11]
- id: 19
  pose: [-8.35, -9.2, -0.51]
- id: 20
  pose: [-8.08, 1.5, -0.86]
groups:
- name: g1
  leader: 1
  members: [1, 2, 3, 4, 5]
  formation: {shape: wedge, spacing: 1.5}
- name: g2
  leader: 6
  members: [6, 7, 8, 9, 10]
  formation: {shape: wedge, spacing: 1.5}
- name: g3
  leader: 11
  members: [11, 12, 13, 14, 15]
  formation: {shape: wedge, spacing: 1.5}
- name: g4
  leader: 16
  members: [16, 17, 18, 19, 20]
  formation: {shape: wedge, spacing: 1.5}
leaders_formation:
  shape: line
  spacing: 5.0
  members: [6, 11, 16]
leader:
  id: 1
  path: {type: circle, v: 1.0, omega: 0.05}
topology: {mode: flat}
controller:
  law: gcf
  gains: {k_x: 1.5, k_y: 2.0, k_theta: 0.5, k_a: 0.5, k_b: 0.5}
  max_age: 0.5
