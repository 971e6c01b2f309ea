format: chute_mapper.tuned_reactive/1
scenario:
  name: large_scale
  digest: 391bcba0ae516a53
params:
  scale: 1.0
  reserve: 0.4
  memory: 4.0
  min_recirculated: 1.0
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
    mean: 0.135281
    worst: 0.148324
    worst_group: 8
  plain:
    mean: 0.152749
    worst: 0.172521
    worst_group: 6
grid:
  scale:
  - 0.5
  - 1.0
  - 1.5
  - 2.0
  reserve:
  - 0.0
  - 0.1
  - 0.25
  - 0.4
  - 0.55
  - 0.7
  memory:
  - 0.0
  - 1.0
  - 2.0
  - 4.0
  - 8.0
  min_recirculated:
  - 1.0
  - 3.0
command: chute-mapper tune-reactive --scenario large_scale --days 2
created: '2026-12-14'
