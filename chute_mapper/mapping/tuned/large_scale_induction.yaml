format: chute_mapper.tuned_induction/1
scenario:
  name: large_scale
  digest: 391bcba0ae516a53
params:
  scale: 0.95
  reserve: 0.0
  recirc_weight: 0.5
validation:
  seed: 900001
  days_per_group: 2
  groups:
  - 1
  - 2
  - 3
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
  - 10
  - 11
  - 12
  - 13
  - 14
  - 15
  - 16
  - 17
  - 18
  - 19
  - 20
  - 21
  tuned:
    mean: 0.0642
    worst: 0.087343
    worst_group: 19
  plain:
    mean: 0.128391
    worst: 0.204957
    worst_group: 6
grid:
  scale:
  - 0.5
  - 0.6
  - 0.7
  - 0.75
  - 0.8
  - 0.85
  - 0.9
  - 0.95
  - 1.0
  - 1.1
  - 1.25
  - 1.5
  - 2.0
  - 3.0
  reserve:
  - 0.0
  - 0.1
  - 0.25
  recirc_weight:
  - 0.0
  - 0.5
  - 1.0
  - 2.0
command: chute-mapper tune-reactive --rule induction --scenario large_scale
created: '2026-12-14'
