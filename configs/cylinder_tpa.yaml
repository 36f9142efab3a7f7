# Texture profile analysis of a gel cylinder (20 mm diameter, 20 mm high, cut with a cork
# borer) under a 50 mm platen: two compressions of 25 % strain. Axisymmetric: the mesh is the
# r–z half-section, x the radius from the axis at x = 0. Synthetic experiment in
# sample_data/cylinder_tpa (scripts/make_schedule_samples.py). All quantities SI.
geometry:
  section: axisymmetric
  radius: 0.01       # m
  height: 0.02       # m
  mesh: {nx: 20, ny: 40, pattern: crossed}   # 20 cells across the radius, 40 over the height

material:            # the model `simulate` runs (here: the values that made the sample data)
  density: 1050.0    # kg/m³
  poisson: 0.4       # taken as known for the force fit
  branches:
    - {type: maxwell, E: 3.0e4, c: 6.0e5}   # τ = 20 s
    - {type: maxwell, E: 6.0e4, c: 3.0e4}   # τ = 0.5 s

protocol:            # the texture analyser's program: two bites 5 mm deep at 1 mm/s, 5 s apart
  plate: {radius: 0.025, contact: stick}    # a platen wider than the cylinder: the whole top
  floor: fixed
  steps:
    - {move: 0.005, speed: 1.0e-3}
    - {move: -0.005, speed: 1.0e-3}
    - {hold: 5.0}
    - {move: 0.005, speed: 1.0e-3}
    - {move: -0.005, speed: 1.0e-3}

solver:
  rtol: 1.0e-5
  output_interval: 0.5  # s

experiment:
  force: ../sample_data/cylinder_tpa/cylinder_tpa.csv   # time_s, distance_mm, force_N

fit:
  layers: 2
  mode: free
