# Texture profile analysis (two compression cycles) of a soft gel; synthetic experiment in
# sample_data/tpa (scripts/make_schedule_samples.py). All quantities SI: m, s, N, Pa, Pa·s.
geometry:
  width: 0.06        # m
  height: 0.02       # m
  thickness: 0.03    # m (out of plane)
  mesh: {nx: 40, ny: 20, pattern: crossed}

material:            # the model `simulate` runs (here: the values that made the sample data)
  density: 1100.0    # kg/m³
  poisson: 0.35      # taken as known for the force fit (or give fit-force --shape-fit)
  branches:
    - {type: maxwell, E: 2.0e4, c: 2.0e5}   # τ = 10 s
    - {type: maxwell, E: 5.0e4, c: 2.5e4}   # τ = 0.5 s

protocol:            # the texture analyser's program: two bites, 25 % strain, 5 s apart
  plate: {width: 0.02, center: 0.03, contact: stick}
  floor: fixed
  steps:
    - {move: 0.005, speed: 1.0e-3}    # first compression, 5 mm at 1 mm/s
    - {move: -0.005, speed: 1.0e-3}   # back to the trigger height; the gel lets go on the way
    - {hold: 5.0}                     # wait: the gel recovers part of its height
    - {move: 0.005, speed: 1.0e-3}    # second compression (meets the recovered surface)
    - {move: -0.005, speed: 1.0e-3}

solver:
  rtol: 1.0e-5
  output_interval: 0.5  # s

experiment:
  force: ../sample_data/tpa/tpa.csv   # time_s, distance_mm, force_N (a texture analyser export)

fit:
  layers: 2
  mode: free
