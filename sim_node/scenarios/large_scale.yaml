# Section 5.2.1: the large-scale floor. Every choice is explained in docs/model.md.
name: large_scale
description: >-
  120 destinations, 187 eject chutes, 11 hours of 5-minute steps, actions 0..10, chutes released when a
  destination's vehicle is full or departs, recirculated packages re-enter induction at the next step,
  21 induction groups learned by SAA from a synthetic four-year history.
floor:
  n_destinations: 120
  n_chutes: 187
  n_steps: 132
  step_minutes: 5
  action_max: 10
  chute_capacity: 20
  vehicle_capacity: 1500
  induct_capacity: 2900
  recirculation_reenters: true
  chute_cost: 2.0
  departures:
    periods_steps: [24, 36, 48]
    seed: 11
induction:
  kind: history
  volume: 200000
  volume_mode: per_day
  history:
    first_iso_year: 2021
    years: 4
    groups_per_year: [5, 6, 5, 5]
    seed: 2024
    popularity_sigma: 1.0
    drift_sigma: 0.45
    season_amplitude: 0.35
    peak_weeks: [47, 48, 49, 50, 51, 52]
    peak_boost: 0.6
    residential_fraction: 0.5
    business_fraction: 0.3
    weekend_factor: 0.4
    day_noise_sigma: 0.12
    waves:
      - {center_hours: 2.0, width_hours: 1.2}
      - {center_hours: 5.5, width_hours: 1.5}
      - {center_hours: 8.5, width_hours: 1.2}
    wave_concentration: 0.6
    wave_drift: 0.5
    base_level: 0.15
