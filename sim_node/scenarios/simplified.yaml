# Section 5.1 and App. C: the simplified floor. Every choice is explained in docs/model.md.
name: simplified
description: >-
  20 destinations, 10 eject chutes, 1,200 packages a step, 10 steps of 30 minutes, actions {0, 1},
  9 induction groups N(mu_g, 2) over destinations (eq. 14), infinite vehicle capacity.
floor:
  n_destinations: 20
  n_chutes: 10
  n_steps: 10
  step_minutes: 30
  action_max: 1
  chute_capacity: 500
  vehicle_capacity: null
  induct_capacity: null
  recirculation_reenters: false
  chute_cost: 0.0
  departures: null
induction:
  kind: normal_groups
  volume: 1200
  volume_mode: per_step
  normal_groups:
    means: [-4, -3, -2, -1, 0, 1, 2, 3, 4]
    sigma: 2.0
