format: chute_mapper.tuned_reactive/1
scenario:
  name: simplified
  digest: e4b008b5e9bb5393
params:
  scale: 1.0
  reserve: 0.0
  memory: 0.0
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
  tuned:
    mean: 0.108829
    worst: 0.130958
    worst_group: 1
  plain:
    mean: 0.108829
    worst: 0.130958
    worst_group: 1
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
command: chute-mapper tune-reactive --scenario simplified --days 2
created: '2026-12-14'
