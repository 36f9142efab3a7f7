# Japanese sweets (paper Table II, dual-moduli model), synthetic experiment in sample_data/sweets.
# All quantities SI: m, s, Pa, Pa·s, kg/m³.
geometry:
  width: 0.06        # m
  height: 0.02       # m
  thickness: 0.03    # m (out of plane)
  # g converges slowly (the stick plate's edges are singular): on this mesh it is ~2 % too stiff.
  # Fits (fit.mesh: continuum) also solve on two uniform refinements of it and extrapolate g,
  # the held-shape field and Σc to zero cell size: they give the specimen's constants.
  mesh: {nx: 40, ny: 20, pattern: crossed}

material:            # the model `simulate` runs (here: the values that made the sample data);
                     # fits ignore E/c/alpha and write a fit file with the same block
  density: 1300.0    # kg/m³
  poisson: 0.3353
  branches:
    - {type: maxwell, E: 1.0553e4, c: 6.6093e6, alpha: 6.6027e6}
    - {type: maxwell, E: 3.7340e4, c: 7.8618e4, alpha: 3.7403e4}

protocol:
  plate: {width: 0.02, center: 0.03, contact: stick}
  floor: fixed
  speed: 1.0e-3      # m/s
  push_time: 5.0     # s
  hold_time: 60.0    # s
  recovery_time: 200.0  # s

solver:
  rtol: 1.0e-5       # error-controlled steps (set dt: s for fixed steps)
  output_interval: 1.0  # s
  mass: lumped

experiment:
  force: ../sample_data/sweets/force.csv
  markers: ../sample_data/sweets/markers.csv
  final_time: 265.0  # s, when the final shape was photographed

fit:
  layers: 2
  mode: auto         # free; Σc fixed when fit-force gets --shape-fit
  seed: 0
  starts: 16
