# Texture profile analysis at large strain: a soft food cylinder (20 mm diameter, 10 mm high)
# under a 50 mm platen, two compressions of 35 % of its height. At this strain the linear
# model (Eq. 29) misses the stiffening and the changing contact area, so the model is
# finite-strain: Maxwell branches F = F_e F_v with Mooney–Rivlin springs (docs/finite_strain.md).
# Axisymmetric: the mesh is the r–z half-section, x the radius. Synthetic experiment in
# sample_data/tpa_large (scripts/make_finite_sample.py). All quantities SI.
geometry:
  section: axisymmetric
  radius: 0.01       # m
  height: 0.01       # m
  mesh: {nx: 10, ny: 10, pattern: crossed}   # 10 cells across the radius, 10 over the height

material:            # the model `simulate` runs (here: the values that made the sample data)
  strain: finite
  stiffening: {law: mooney-rivlin, w: 0.35}  # fit-force fits w with the branches
  density: 1050.0    # kg/m³
  poisson: 0.45      # taken as known for the force fit
  branches:
    - {type: maxwell, E: 3.0e4, c: 6.0e5}   # τ = 20 s
    - {type: maxwell, E: 6.0e4, c: 3.0e4}   # τ = 0.5 s

protocol:            # the texture analyser's program: two bites 3.5 mm deep at 1 mm/s, 5 s apart
  plate: {radius: 0.025, contact: stick}    # a platen wider than the cylinder: the whole top
  floor: fixed
  steps:
    - {move: 0.0035, speed: 1.0e-3}
    - {move: -0.0035, speed: 1.0e-3}
    - {hold: 5.0}
    - {move: 0.0035, speed: 1.0e-3}
    - {move: -0.0035, speed: 1.0e-3}

solver:
  # the force's time error at 5e-4 is 0.0022 N RMS on 10 x 10, 5 % of the data's noise
  # (benchmarks/bench_finite_tolerance.py: 1e-3 gives 0.0068 N, 1e-4 0.0018 N at 1.6 x the time)
  rtol: 5.0e-4
  output_interval: 0.5  # s

experiment:
  force: ../sample_data/tpa_large/tpa_large.csv   # time_s, distance_mm, force_N

fit:
  layers: 2
  mode: free
