format: chute_mapper.tuned_induction/1
scenario:
  name: simplified
  digest: e4b008b5e9bb5393
params:
  scale: 1.1
  reserve: 0.0
  recirc_weight: 0.0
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
    mean: 0.108819
    worst: 0.130958
    worst_group: 1
  plain:
    mean: 0.108829
    worst: 0.130958
    worst_group: 1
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
command: chute-mapper tune-reactive --rule induction --scenario simplified
created: '2026-12-14'
