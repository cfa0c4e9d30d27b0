# HAVE pipeline parameters: the single source of truth. One section per stage (or per group of
# stages); every key is commented. `have.config.load_params` checks the whole file before any stage
# does work: an unknown, missing or mistyped key fails naming it. Change a value with
#   dvc exp run -S section.key=value
# and only the stages that declare that section in dvc.yaml re-run.

theory:
  seed: 0                # root seed of the theory stage; every simulated point derives its own stream (SeedSequence)
  trials: 10000          # Monte Carlo trials per simulated point (paper: 10k)
  binary:                # Theorems A / A' (App. A.1, A.2): figures/theory_binary.png, tables/theory_examples.tex
    n_grid: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 14, 16, 18, 20]  # N values simulated (closed form drawn for every N up to the max)
    pairs:               # [p_G, p_V] per Theorem A curve; [0.2, 0.9] is the paper's "weak generator, good verifier" case
      - [0.2, 0.9]
      - [0.5, 0.6]
      - [0.5, 0.9]
      - [0.9, 0.9]
      - [0.5, 0.4]       # p_V < 0.5: the verifier hurts (Theorem A's "only if")
    dependent_triples:   # [p_G, p_V1, p_V0] per Theorem A' curve; gain iff p_V1 + p_V0 > 1
      - [0.3, 0.9, 0.6]  # sum 1.5: gain
      - [0.3, 0.6, 0.9]  # sum 1.5: gain
      - [0.3, 0.7, 0.3]  # sum 1.0: no change
      - [0.3, 0.4, 0.4]  # sum 0.8: loss
    examples:            # [N, p_G, p_V] rows of the numerical-example table
      - [2, 0.9, 0.9]    # paper Sec. 4: 0.9 -> 0.972
      - [10, 0.2, 0.9]   # paper App. A.1: weak generator lifted ~3x with 10 samples
      - [5, 0.5, 0.7]
      - [10, 0.5, 0.5]   # p_V = 0.5: no change
      - [10, 0.5, 0.4]   # p_V < 0.5: worse than naive
  gaussian:              # R ~ N(mu_G, sigma_G^2), V = R + N(0, sigma_V^2) (App. A.3): figures/theory_gaussian.png
    n: 50                # N fixed in the sigma_G / sigma_V panels (paper: 50)
    sigma_g: 1.0         # sigma_G fixed in the N / sigma_V panels (paper: 1.0)
    sigma_v: 0.5         # sigma_V fixed in the N / sigma_G panels (paper: 0.5)
    mu_g: 0.0            # generator mean reward; the gain does not depend on it
    n_grid: [1, 2, 3, 5, 10, 20, 50, 100, 200]             # N values of the gain-vs-N panel
    sigma_g_grid: [0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0]  # sigma_G values of the gain-vs-sigma_G panel
    sigma_v_grid: [0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0]   # sigma_V values of the gain-vs-sigma_V panel
  gmm:                   # R ~ 0.5 N(-0.5, sigma_G^2) + 0.5 N(0.5, sigma_G^2), Gaussian verifier noise: figures/theory_gmm.png
    n: 20                # N fixed in the sigma_G / sigma_V panels (paper: 20)
    sigma_g: 1.0         # per-mode std sigma_G fixed in the other panels (paper: 1.0)
    sigma_v: 0.5         # verifier noise sigma_V fixed in the other panels (paper: 0.5)
    n_grid: [1, 2, 3, 5, 10, 20, 50, 100, 200]             # N values of the gain-vs-N panel
    sigma_g_grid: [0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0]  # sigma_G values (0: two point masses at +-0.5)
    sigma_v_grid: [0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0]   # sigma_V values of the gain-vs-sigma_V panel
  uniform:               # R ~ U(0, 1), Gaussian verifier noise: figures/theory_uniform.png
    n: 20                # N fixed in the sigma_V panel (paper: 20)
    sigma_v: 0.5         # verifier noise sigma_V fixed in the N panel (paper: 0.5)
    n_grid: [1, 2, 3, 5, 10, 20, 50, 100, 200]             # N values of the gain-vs-N panel
    sigma_v_grid: [0.0, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0]  # sigma_V values of the gain-vs-sigma_V panel
  pairwise:              # R ~ U(0, 1), verifier with pairwise accuracy p_V (calibrated Gaussian noise): figures/theory_pairwise.png
    n: 20                # N fixed in the p_V panel (paper: 20)
    p_v: 0.8             # P(V(a) > V(b) | R(a) > R(b)) fixed in the N panel (paper: 0.8)
    n_grid: [1, 2, 3, 5, 10, 20, 50, 100, 200]             # N values of the gain-vs-N panel
    p_v_grid: [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0]  # p_V values of the gain-vs-p_V panel

assets:
  seed: 0                     # root seed of every sampled dimension, layout and split
  categories: [storage_furniture, refrigerator, microwave, oven, dishwasher, washing_machine, safe,
               box, trash_can, laptop, table, kitchen_pot, bucket, door, window, toilet, kettle,
               stapler, switch, folding_chair, phone]   # procedural categories to build
  instances_per_category: 6   # instances of each category...
  instances_override: {}      # ...except these, e.g. {storage_furniture: 12}
  train_fraction: 0.8         # fullset task: fraction of each category's instances in train
  min_diagonal: 0.5           # m; smaller objects (closed bbox diagonal) are scaled up to this so the 2.8 m camera sees them; 0 = real sizes
  heldout:
    train_categories: [storage_furniture, refrigerator, microwave, trash_can, laptop, toilet, window,
                       kettle, stapler, switch, folding_chair]   # paper App. E.1: the 11 seen categories
    test_categories: [box, phone, dishwasher, safe, oven, washing_machine, table, kitchen_pot,
                      bucket, door]                              # the 10 unseen categories
  doors:
    geometries: 8             # multimodal door geometries; 2 variants with a handle (push/pull), 4 without
    handle_fraction: 0.5      # probability that a geometry has a handle
    train_fraction: 0.75      # fraction of geometries (with all their variants) in the doors train split

env:
  points: 512                   # points per observation after subsampling (paper: 1200)
  image_size: 128               # side of the square depth/segmentation image (px); 128 px ~1.2 ms/render
  time_step: 0.004166666666666667  # physics tick, 1/240 s
  top_k: 5                      # candidate contact points tried in order until one touches the object
  success_threshold: 0.9        # success: opened fraction >= this
  steps_to_open_threshold: 0.05 # "steps to open" (doors): first step with opened fraction > this
  merge_fixed_links: true       # load URDFs with URDF_MERGE_FIXED_LINKS (grasps on welded handles work)
  unstable_overshoot: 0.25      # joint past a limit by > this x range (or NaN) -> step rolled back, "sim_unstable"
  oracle_probes: 32             # GT candidates the oracle dry-runs per step to skip blocked approaches (0 = off)
  camera:
    radius_range: [2.6, 3.0]          # random data views: distance to the look-at point (m), uniform
    azimuth_range_deg: [30.0, 150.0]  # random data views: azimuth, uniform; 90 = straight in front (-x side)
    elevation_range_deg: [30.0, 60.0] # random data views: elevation above the horizon, uniform
    fixed_radius: 2.8                 # eval view distance (m)
    fixed_azimuth_deg: 90.0           # eval view azimuth (FlowBot3D's camera at (-2, 0, 2))
    fixed_elevation_deg: 45.0         # eval view elevation
    target_offset: [0.0, 0.0, 0.0]    # look-at = centre of the closed object's bounding box + this (m)
    fov_deg: 40.0                     # vertical field of view; frames ~2 m at 2.8 m
    near: 0.1                         # projection near plane (m)
    far: 10.0                         # projection far plane (m)
  suction:
    offset: 0.2             # gripper starts at g + offset * d_hat (m)
    speed: 0.4              # approach and pull speed (m/s)
    max_approach_steps: 500 # ticks of approach before giving up (0.83 m)
    pull_steps: 100         # ticks of pulling once attached (0.167 m)
    max_force: 500.0        # suction constraint max force (N); finite so over-pulls slip, not explode
    mass: 10.0              # gripper mass (kg); heavy so the velocity-driven body drags the part
    half_extents: [0.01, 0.01, 0.02]  # gripper box half sizes (m); z is the suction axis

oracle:
  seed: 0               # root seed of the oracle-check episodes (viewpoints, point subsampling)
  steps: 30             # step budget per episode (paper: 30)
  viewpoint: fixed      # "fixed": the evaluation camera; "random": random data viewpoints
  min_success: 0.95     # every category should reach this oracle success rate; the assets stage warns below it

# How stages spread work. Results are identical whatever these are (tested), so no stage declares
# this section in dvc.yaml: changing workers or backend invalidates nothing.
executor:
  backend: local          # "local": process pool on this machine; "ray": Ray tasks (pip install -e '.[ray]')
  workers: 2              # local worker processes; 0 or 1 = serial, in-process (debugging)
  ray_address: ""         # ray: cluster address; "" = $RAY_ADDRESS, else start a local Ray
  num_cpus: 1.0           # ray: CPUs reserved per task
  threads_per_worker: 1   # torch/BLAS threads per worker; keep workers x threads <= cores (2 here)
