# Creep of a dough under a constant plate force, then removal; synthetic experiment in
# sample_data/creep (scripts/make_schedule_samples.py). All quantities SI: m, s, N, Pa, Pa·s.
geometry:
  width: 0.06        # m
  height: 0.02       # m
  thickness: 0.03    # m (out of plane)
  mesh: {nx: 40, ny: 20, pattern: crossed}

material:
  density: 1200.0    # kg/m³
  poisson: 0.4       # taken as known for the force fit
  branches:
    - {type: maxwell, E: 8.0e3, c: 4.0e6}   # τ = 500 s: the dough's slow flow
    - {type: maxwell, E: 2.0e4, c: 2.0e4}   # τ = 1 s

protocol:
  plate: {width: 0.02, center: 0.03, contact: stick}
  floor: fixed
  steps:
    - {force: 1.0, time: 120.0}   # creep: 1 N held for 120 s, the plate sinks in
    - {release: 60.0}             # plate taken away: free recovery

solver:
  rtol: 1.0e-5
  output_interval: 1.0  # s

experiment:
  force: ../sample_data/creep/creep.csv   # time_s, distance_mm, force_N

fit:
  layers: 2
  mode: free
