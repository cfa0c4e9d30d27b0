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
  source: procedural          # fullset / heldout objects: procedural, or partnet (docs/partnet.md; doors stay procedural)
  partnet_root: ""            # source partnet: folder of PartNet-Mobility objects, <id>/mobility.urdf or <Category>/<id>/
  partnet_parts: [door, drawer, lid, window, screen, seat, switch, lever, cover]   # source partnet: parts whose joints are targets ([] = all)
  partnet_split: ""           # source partnet: UMPNet-layout split file of object ids; "" = seeded splits as below
  categories: [storage_furniture, refrigerator, microwave, oven, dishwasher, washing_machine, safe,
               box, trash_can, laptop, table, kitchen_pot, bucket, door, window, toilet, kettle,
               stapler, switch, folding_chair, phone]   # procedural categories to build
  instances_per_category: 6   # instances of each category (partnet: at most; 0 = every one found)...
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

# Training data (stages dataset_generator@{task}, dataset_verifier@{task}; schema in have/data/schema.py).
# Defaults are sized so that all six dataset stages finish in < 8 min on 2 idle cores (measured: ~580 CPU-s
# in total, ~0.22 CPU-s per verifier trajectory, ~3 ms per generator sample). Paper scale:
# verifier.trajectories_per_joint 200 and env.points 1200 (~1.7 CPU-hours per procedural task: executor.backend ray).
dataset:
  splits: [train, test]          # task splits to build (test data: validation losses and analysis)
  generator:
    seed: 0                      # root seed; sample i of (object, joint) derives its own seed from it
    samples_per_joint: 16        # samples per (object, joint) at closed-or-random joint states (paper: not given; GPU scale ~100)
    closed_fraction: 0.5         # of those, the share that is fully closed; the rest uniform in [0, 1] open (ref: 0.5)
    extra_closed: 4              # extra fully closed samples per (object, joint) (the paper's extra closed examples)
    samples_per_shard: 32        # samples per shard file (one shard = object, joint, chunk)
    viewpoint: random            # random data viewpoints (env.camera ranges); "fixed" = the evaluation view
    flow_joints: target          # 3DAF of the target joint only; "all" = every listed joint (FlowBot3D style)
  verifier:
    seed: 0                      # root seed; trajectory t of (object, joint) derives its own seed from it
    trajectories_per_joint: 5    # M history trajectories per (object, joint) (paper: 200, with env.points 1200)
    trajectories_per_shard: 3    # trajectories per shard file (one shard = object, joint, chunk)
    long_history_prob: 0.5       # P(history length ~ U[1, long_history_max]), else U[1, short_history_max] (ref: 0.5)
    long_history_max: 30         # longest history (ref: 30)
    short_history_max: 9         # longest short history (ref: 9)
    random_prob_closed: 0.8      # P(random action) at a step while opened fraction < open_threshold (ref: 0.8)
    random_prob_open: 0.2        # P(random action) at a step once opened >= open_threshold (ref: 0.2)
    open_threshold: 0.1          # opened fraction where the random-action probability switches (ref: 0.1)
    gt_last_prob: 1.0            # P(the last history step is the GT action) (ref: 1.0); else it is drawn like the others;
                                 # below 1 for scale-up runs: with 1 the verifier learns to repeat the last action (docs/paper_scale.md)
    curated_fraction: 0.5        # share of random history actions that are curated failures (ref: 0.5)
    curated_proposals: 3         # curated failures per proposal set, the three kinds in turn (ref: 3)
    uniform_proposals: 7         # uniform random actions per proposal set (ref: 7)
    score_scale: 0.1             # step score s = (change of opened fraction) / score_scale (ref: 0.1)
    min_best_score: 0.1          # proposal target = clip(s / max(s_ref, min_best_score), 0, 1) * 2 - 1 (ref: 0.1)
    target_reference: gt         # s_ref: "gt" = the GT action's score (paper App. B.2: relative to the GT action);
                                 # "best" = the best score in the set (docs/method.md, "Training data"); without a GT action: the best
    truncate_at_success: true    # true (deviation from docs/method.md, "Training data"): a history that opens the part past
                                 # env.success_threshold ends at its last GT step short of it, so proposal sets
                                 # are not labelled at states where the episode is already over
    viewpoint: random            # one random data viewpoint per trajectory; "fixed" = the evaluation view
    failure_history_prob: 0.3    # P(a failure history: 1..short_history_max failed attempts, the curated failures first,
                                 # no GT step), labelled at a closed or barely open state; 0 = the reference's data (docs/design.md)
    object_proposals: 0          # per proposal set: uniform points of the whole object, random directions (0 = the reference;
                                 # a generator's proposals are often off the part: docs/design.md, "Proposals like a generator's")
    flow_proposals: 0            # per proposal set: part points with their GT flow direction + noise (0 = the reference)
    flow_proposal_noise: 0.5     # std of that noise per axis, before re-normalising (0.5: median angle error ~35 deg)
    moved_proposals: 0           # per proposal set: a history action's direction at another part point (0 = the reference)
    curated_spread: 0.0          # curated failures at varied points: the small-flow point from the part's lowest quantile of
                                 # this size, the reversed GT action from the highest (0 = the reference: one strip, the GT point)
    test_trajectories_per_joint: 0  # trajectories per (object, joint) of the test split (validation); 0 = trajectories_per_joint
    informed_history_prob: 0.0   # pick-up task: P(a history lift lies inside the CoM interval the earlier lifts allow; docs/uneven.md)
  verifier_overrides:            # per task, keys of dataset.verifier its data uses instead; {} = none. Only that task's
                                 # stages re-run when its entry changes; add a key with `-S ++`, e.g.
                                 # -S ++dataset.verifier_overrides.doors.trajectories_per_joint=30 (README, "Changing parameters")
    fullset: {}
    heldout: {}
    doors: {trajectories_per_joint: 30, gt_last_prob: 0.5}  # the doors verifier needs more data (docs/design.md, "Doors defaults")
    uneven: {trajectories_per_joint: 40, test_trajectories_per_joint: 4, short_history_max: 10, long_history_prob: 0.0,
             informed_history_prob: 0.5}  # histories of 1-10 lifts (paper App. B.2), half of them in the CoM interval (docs/uneven.md)

# Generator-type models (stages train_generator@{task}, train_cond_generator@{task}, train_flowbot3d@{task};
# docs/method.md, "Generator"; code: have/models, have/train/loop.py, evaluation have/train/generator_eval.py). CPU defaults:
# all 9 trainings with their evaluation finish in < 15 min on 2 cores (measured 13.4 min with the machine
# shared at load 3-6; ~6-7 min extrapolated idle; numbers in docs/paper_scale.md).
# Paper scale (GPU): the override list in docs/paper_scale.md, e.g.
#   dvc exp run -S generator.model.points=1200 -S generator.model.encoder=paper -S generator.model.hidden=128 \
#               -S generator.model.depth=5 -S generator.train.epochs=400 ...
# (paper: 1200 points, 128-d features, DiT depth 5, hidden 128, 4 heads, 400 epochs, batch 32, lr 1e-4, wd 1e-5).
generator:                 # the unconditional 3DAF diffusion generator of HAVE (and the generator-only policy)
  model:
    points: 128            # points per cloud the generator sees (dataset clouds subsampled; paper 1200)
    encoder: cpu           # PointNet++ dense encoder preset: tiny | cpu (1 SA level + global) | paper (FlowBot3D segmentation net)
    feat_dim: 128          # per-point PointNet++ feature size into the DiT (paper 128)
    hidden: 64             # DiT hidden size (paper 128)
    depth: 3               # DiT blocks (paper 5)
    heads: 4               # DiT attention heads (paper 4)
    mlp_ratio: 4.0         # DiT MLP width / hidden
    diffusion_steps: 100   # training diffusion steps, linear betas (ref 100); must be > 20
    learn_sigma: true      # learned variance + hybrid loss (ref true); ignored by DDIM
    sampler: ddim          # ddim (fast, documented option) | ddpm (ancestral over all steps, ref)
    sample_steps: 10       # DDIM steps per decision
    ddim_eta: 0.0          # DDIM noise; 0 = deterministic given the initial noise
    clip_x0: 1.0           # clamp the x0 estimate each step (3DAF components lie in [-1, 1]); null = off
  train:
    seed: 0                # shuffling and diffusion draws of epoch e derive from (seed, e, rank)
    epochs: 4              # paper 400; CPU: 4 x (74 fullset | 50 heldout | 50 doors) optimizer steps
    batch_size: 32         # global batch, split across DDP ranks (paper 32)
    lr: 1.0e-4             # AdamW (paper 1e-4)
    weight_decay: 1.0e-5   # AdamW (paper 1e-5)
    grad_clip: 1.0         # max gradient norm; null = off
    val_every: 1           # validation loss on the test split every epoch (cheap: val_examples clouds, one forward)
    wta_k: 0               # in-loop WTA samples: 0 = off (the WTA-vs-K curve is measured once after training, eval.*)
    val_examples: 64       # validation examples (evenly spaced over the test split); 0 = all
    ckpt_every: 1          # checkpoint every epoch (the resume point)
    num_workers: 0         # DataLoader workers per rank
    device: auto           # auto (CUDA when available) | cpu | cuda; the evaluation runs there too
    threads: 1             # torch threads of the stage: 1 (measured: 2 threads are slower when the 2 cores are shared); 0 = torch's default
  data:
    min_epoch_examples: 1500  # an epoch repeats the train split (whole passes) until it has >= this many examples (doors: 320 -> 5 passes); 0 = one pass
  eval:
    seed: 0                # root seed of the evaluation draws
    wta_ks: [1, 2, 4, 8]   # K values of the winner-take-all cosine error curve on the test split
    wta_examples: 32       # test clouds of the WTA curve (evenly spaced); 0 = all
    batch_size: 8          # clouds sampled together in the WTA curve (x max K rows per forward)
    success_trials: 2      # one-step trials per test (object, joint): closed joint, fixed view, one sample, top-k candidates
    mode_samples: 40       # doors: samples per handle-less test door geometry for the mode coverage
    min_mode_fraction: 0.1 # doors: a mode is covered with at least this share of the samples

cond_generator:            # "Conditional Diffusion" baseline (App. D.6): the generator conditioned on the history
  model:
    points: 128            # as generator.model.points (paper 1200)
    encoder: cpu           # as generator.model.encoder (paper: paper)
    feat_dim: 128          # as generator.model.feat_dim (paper 128)
    hidden: 64             # DiT hidden size (paper 128)
    depth: 3               # DiT blocks (paper 5)
    heads: 4               # DiT heads (paper 4)
    mlp_ratio: 4.0         # DiT MLP width / hidden
    diffusion_steps: 100   # training diffusion steps (ref 100)
    learn_sigma: true      # learned variance + hybrid loss (ref true)
    sampler: ddim          # ddim | ddpm
    sample_steps: 10       # DDIM steps per decision
    ddim_eta: 0.0          # DDIM noise
    clip_x0: 1.0           # clamp the x0 estimate each step; null = off
    hist_encoder: tiny     # PointNet++ global encoders of history actions / results / current cloud: tiny | cpu | paper (cpu: ~2x the step cost)
    hist_dim: 32           # action and result embedding size; transformer width 2 x hist_dim (paper 128)
    hist_layers: 2         # vanilla-transformer layers (paper 4)
    hist_heads: 4          # transformer heads (paper 4)
    hist_ff: 128           # transformer feed-forward width (paper 256)
    history_len: 4         # most recent history steps encoded; 0 = all (paper: all; FlowBotHD: 1)
    action_field_c: 25.0   # history action field d * exp(-c ||p - g||^2), 1/m^2
    p_drop_history: 0.1    # CFG training: probability of replacing a history by the null token
    guidance_scale: 1.0    # CFG at sampling: 0 uncond, 1 cond, >1 extrapolate (paper best 0.5 or 1.0)
  train:
    seed: 0                # as generator.train.seed
    epochs: 3              # paper 400; CPU: 3 x (65 fullset | ~43 heldout | 44 doors) optimizer steps
    batch_size: 32         # paper 32
    lr: 1.0e-4             # AdamW (paper 1e-4)
    weight_decay: 1.0e-5   # AdamW (paper 1e-5)
    grad_clip: 1.0         # max gradient norm; null = off
    val_every: 1           # validation loss every epoch
    wta_k: 0               # in-loop WTA off (eval.* measures the curve after training)
    val_examples: 64       # validation examples; 0 = all
    ckpt_every: 1          # checkpoint every epoch
    num_workers: 0         # DataLoader workers
    device: auto           # auto | cpu | cuda
    threads: 1             # torch threads of the stage; 0 = torch's default
  data:
    min_epoch_examples: 1200  # repeat small train splits (doors: 283 -> 5 passes) up to this many examples per epoch; 0 = one pass
    history_prefixes: 3    # states per verifier trajectory used as examples: evenly spaced over 0..L, both ends (start: no history); 0 = all
  eval:
    seed: 0                # root seed of the evaluation draws
    wta_ks: [1, 2, 4, 8]   # WTA curve K values (test clouds with their verifier histories)
    wta_examples: 32       # test clouds of the WTA curve; 0 = all
    batch_size: 8          # clouds sampled together
    success_trials: 2      # one-step trials per test (object, joint), acting with an empty history
    mode_samples: 40       # doors: samples per handle-less test door geometry (empty history)
    min_mode_fraction: 0.1 # doors: covered-mode share

flowbot3d:                 # FlowBot3D baseline: PointNet++ regressor of the 3DAF (one deterministic prediction)
  model:
    points: 128            # paper 1200
    encoder: cpu           # paper: paper
    feat_dim: 128          # per-point feature size before the 3-d head
    l2_weight: 1.0         # FlowBot3D's per-point squared L2 loss, every cloud weighted equally
    cos_weight: 0.0        # extra (1 - cosine) term on moving points (FlowBot3D's release: none)
  train:
    seed: 0                # shuffling seed
    epochs: 3              # CPU: 3 x (74 | 50 | 50) steps; paper scale: 400 like the generators
    batch_size: 32         # paper 32
    lr: 1.0e-4             # AdamW (paper 1e-4)
    weight_decay: 1.0e-5   # AdamW (paper 1e-5)
    grad_clip: 1.0         # max gradient norm; null = off
    val_every: 1           # validation loss every epoch
    wta_k: 0               # in-loop metric off (deterministic: the eval's K = 1 error is its cosine error)
    val_examples: 64       # validation examples; 0 = all
    ckpt_every: 1          # checkpoint every epoch
    num_workers: 0         # DataLoader workers
    device: auto           # auto | cpu | cuda
    threads: 1             # torch threads of the stage; 0 = torch's default
  data:
    min_epoch_examples: 1500  # repeat small train splits (doors) up to this many examples per epoch; 0 = one pass
  eval:
    seed: 0                # root seed of the evaluation draws
    wta_ks: [1]            # deterministic: every K gives the same error
    wta_examples: 32       # test clouds of the error; 0 = all
    batch_size: 8          # clouds per forward
    success_trials: 2      # one-step trials per test (object, joint)
    mode_samples: 40       # doors: "samples" (repeats of the one prediction): a single mode by construction
    min_mode_fraction: 0.1 # doors: covered-mode share

# Verifiers (stages train_verifier@{task}-{variant}, verifier_summary; have/models/verifier.py,
# have/train/verifier_train.py, have/train/verifier_eval.py). The training stages declare
# verifier.model, verifier.train and their task's verifier.train_overrides entry only, so
# `-S verifier.samples=...` re-runs evaluation alone.
# CPU default: all 24 trainings (3 tasks x 8 variants) in < 10 min on 2 idle cores. Paper scale
# (docs/paper_scale.md), e.g. on a GPU:
#   dvc exp run -S env.points=1200 -S dataset.verifier.trajectories_per_joint=200 \
#     -S verifier.model.d_model=128 -S verifier.model.layers=4 -S verifier.model.heads=4 \
#     -S verifier.model.ffn=256 -S 'verifier.model.pn_k=[32,32]' -S 'verifier.model.pn_ratios=[0.2,0.25]' \
#     -S 'verifier.model.pn_sa_mlps=[[64,64,128],[128,128,256]]' -S 'verifier.model.pn_global_mlp=[256,512]' \
#     -S verifier.train.points=0 -S verifier.train.max_history=0 -S verifier.train.proposals=0 \
#     -S verifier.train.epochs=50 -S verifier.train.patience=10 -S verifier.train.steps_per_epoch=0 \
#     -S verifier.train.batch_size=32 -S verifier.train.val_examples=0 -S verifier.train.device=cuda
verifier:
  samples: {fullset: 10, heldout: 10, doors: 10, uneven: 10}  # N action proposals per decision at evaluation time,
                           # per task (every task named) or one number for all (evaluation stages only; paper: 10;
                           # uneven objects 20: -S verifier.samples.uneven=20, +4 min, no gain measured: docs/uneven.md)
  model:                   # the "have" base architecture; every variant overrides a few keys of it (variant_config)
    variant: have          # base architecture: "have" (explicit attention, Sec. 5.2); the matrix sets the ablations
    action: dense          # action representation: "dense" field d*exp(-c|p-g|^2) (Sec. 5.3); "sparse" = App. D.2
    result: flow           # history result: "flow" = E_obs(o_{i-1}, observation flow); "pcd" = raw clouds (App. D.4)
    d_model: 64            # token width d of both transformers and the point encoders' output (paper 128)
    heads: 4               # attention heads per transformer (paper 4)
    layers: 2              # layers per transformer (paper 4)
    ffn: 128               # feed-forward width per transformer layer (paper 256)
    dropout: 0.0           # dropout inside the transformers (paper: not stated)
    c: 5.0                 # dense action field constant, m^-2 (authors' release: 5)
    w_final: 1.0           # weight of the final-score MSE
    w_uncond: 1.0          # weight of the unconditional-score MSE (0 = the no_uncond_loss ablation)
    w_hist: 1.0            # weight of the history-score MSE (0 = the no_history_loss ablation)
    hist_head: decoder     # history-score head: "decoder" = the shared score decoder (paper); "linear" (authors' release)
    mu_momentum: 0.99      # EMA momentum of mu_qk, the unconditional slot's logit (ref 0.99)
    flow_scale: 10.0       # observation flow x this before E_obs: metres (~0.08 on a moving point) to unit size (paper silent; docs/design.md)
    pos_scale: 0.25        # amplitude of the transformers' sinusoidal positional encoding (1 = Vaswani's; small: content decides attention)
    action_summary: 30.0   # E_action also embeds the action field's sharpened centroid and direction (power; 0 = off, the paper's E_action; docs/design.md)
    pn_ratios: [0.25, 0.25]  # PointNet++ (E_action, E_obs): FPS ratio per set-abstraction level (paper 0.2, 0.25)
    pn_radii: [0.2, 0.4]     # ball-query radius per level, m (paper 0.2, 0.4)
    pn_k: [8, 8]             # neighbours per ball per level (paper 32, 32)
    pn_sa_mlps: [[16, 16, 32], [32, 32, 64]]  # shared-MLP widths per level (paper [64,64,128], [128,128,256])
    pn_global_mlp: [64, 128]   # widths of the global set abstraction before the map to d_model (paper 256, 512)
  train:                   # have.train.verifier_train.VerifierTrainConfig
    seed: 0                # root seed: validation hold-out, point subsampling, init, shuffling, proposal draws
    epochs: 30             # maximum epochs; early stopping usually ends sooner (paper: 50)
    patience: 8            # stop after this many epochs without a validation-loss improvement; 0 = never early
    min_delta: 0.0         # an improvement must lower the best validation loss by more than this
    steps_per_epoch: 10    # optimiser steps per epoch, on a fresh random subset each epoch; 0 = a full pass
    batch_size: 16         # decisions (trajectories) per batch (paper scale: 32)
    lr: 1.0e-3             # AdamW learning rate (paper 1e-4; at <= 300 CPU steps 1e-3 learns the history, 1e-4 does not: docs/design.md)
    weight_decay: 1.0e-5   # AdamW weight decay
    grad_clip: 1.0         # max global gradient norm; null = none
    val_fraction: 0.2      # share of the train split's trajectories held out for validation / early stopping
    val_examples: 32       # validation trajectories per epoch (evenly spaced over the held-out part; early stopping); 0 = all
    points: 64             # points per cloud, subsampled deterministically at load time; 0 = all (env.points)
    max_history: 8         # keep the most recent steps of each history; 0 = all (paper: up to 30)
    proposals: 8           # training proposals per set: the GT action + random others, redrawn per epoch; 0 = all
    threads: 1             # torch threads per training process (stages run one at a time)
    device: auto           # "auto": CUDA when available, else CPU; "cpu"; "cuda"
  train_overrides:         # per task, keys of verifier.train its trainings use instead; {} = none (e.g.
                           # -S ++verifier.train_overrides.doors.lr=3e-4 re-trains the doors verifiers alone)
    fullset: {}
    heldout: {}
    doors: {epochs: 60, steps_per_epoch: 20, patience: 0}     # 1200 steps on the 30-per-joint doors data (docs/design.md)
    uneven: {epochs: 60, steps_per_epoch: 20, patience: 0}    # 1200 steps: at 300 HAVE barely used the tilts (docs/uneven.md, "Models")
  variants: [have, no_history_loss, no_uncond_loss, sparse_action, pcd_as_result, vanilla_transformer, small, big]  # the train_verifier matrix and the summary rows
  task_variants: {fullset: [], heldout: [], doors: [], uneven: [have]}  # per task, the variants trained instead; [] = variants
                           # (the uneven table has HAVE rows only)

# Closed-loop evaluation (stages evaluate@{fullset,heldout,doors}; have/eval/rollout.py, metrics.py,
# config.py; docs/method.md, "Evaluation"). Every policy of `policies.<task>` on the task's `split` objects (at most
# max_objects_per_category.<task> per category, the first by id) x every movable joint x `trials`,
# from fully closed on the fixed camera; N = verifier.samples proposals per decision after step 0.
# Paper protocol: steps 30, trials 5, every test object, every table row (paper scale, e.g.
#   dvc exp run -S evaluate.trials=5 -S evaluate.max_objects_per_category.heldout=0 -S evaluate.policy.cc_max_resamples=50).
# CPU default sized to ~15-18 min for the three stages at 2 workers. Measured (CPU-s per episode, serial, 1 thread,
# real checkpoints, 30 steps, N 10; fullset sample of 6 test objects): flowbot3d 0.25, flowbothd 1.4,
# flowbothd_cc 11.7 (5 CC rounds; ~0.25 CPU-s per round), generator_only 1.4, cond_diffusion 1.4, have 3.5,
# have_est_flow 3.9, oracle_sampler 4.3, oracle_verifier 1.2, ablations 3.8-6.6: ~0.22-0.27 CPU-s per
# HAVE-type step, ~90% of it the generator's N = 10 samples. evaluate@doors at these defaults: 80 episodes,
# 521 CPU-s (12.6 min wall on a machine shared at load ~5; ~4.5 min on 2 idle cores). Estimated totals:
# fullset ~1050, heldout ~520, doors ~520 CPU-s, i.e. ~17 min at 2 workers.
evaluate:
  seed: 0                  # root seed of every episode (have.eval.rollout.episode_seed: object, joint, trial) and the bootstrap
  steps: {fullset: 30, heldout: 30, doors: 30, uneven: 5}  # step budget per episode, stopping at the first success
                           # (paper: 30; uneven objects 5), per task or one number for all
  trials: {fullset: 1, heldout: 1, doors: 3, uneven: 1}  # episodes per (policy, object, joint), per task or one number for all
                           # (uneven: the unseen set, 100 objects; paper 3: -S evaluate.trials.uneven=3, +2 x 700 episodes, ~8 min)
                           # (paper 5). Doors: 8 test doors, so 3 trials give 24 episodes per policy (docs/design.md,
                           # "Evaluation statistics"); each trial costs ~350 s (doors), ~560 s (fullset), ~280 s (heldout)
  split: test              # evaluation split of each task (paper: test; "train" = the overfitting check)
  max_objects_per_category: {fullset: 0, heldout: 1, doors: 0, uneven: 0}  # objects kept per category, first by id; 0 = all
                           # (fullset test: 21 objects, 1 per category; heldout test: 60 in 10 categories; doors test: 8 doors)
  bootstrap: 1000          # resamples of the 95% bootstrap intervals over objects; 0 = none
  policies:                # policies per task, in table order (names: have/eval/policies.py POLICY_NAMES)
    fullset: [flowbot3d, flowbothd, flowbothd_cc, generator_only, cond_diffusion, have, have_est_flow,
              oracle_sampler, oracle_verifier, have_no_uncond_loss, have_no_history_loss, have_pcd_as_result,
              have_sparse_action]                                       # Table 1 rows
    heldout: [flowbot3d, flowbothd, flowbothd_cc, generator_only, cond_diffusion, have, have_est_flow,
              have_no_uncond_loss, have_no_history_loss, have_pcd_as_result, have_sparse_action]
                           # App. E held-out table rows (CPU default without the oracle rows; add oracle_sampler, oracle_verifier)
    doors: [flowbot3d, flowbothd, flowbothd_cc, generator_only, cond_diffusion, have, have_no_uncond_loss,
            have_no_history_loss, have_pcd_as_result, have_sparse_action]  # door bar-plot rows (Sec. 6.1)
    uneven: [flowbot3d, flowbothd, generator_only, cond_diffusion, have, have_cond, oracle_sampler]  # Table uneven-object-val rows
  extra_splits: {uneven: {train: 5}}  # task -> {split: trials} evaluated beside `split` (the rod set is the uneven
                           # task's train split: paper 5 trials per rod, 3 per unseen object)
  reference: {uneven: have_cond}  # task -> the policy paired differences are taken from (default have; uneven: HAVE + Cond)
  policy:                  # have.eval.policies.PolicyParams: how every policy is built
    max_history: 0         # the verifier sees at most the last K steps; 0 = all (also capped by what it was trained on)
    flow_noise: 0.0        # std (m) of Gaussian noise on the observation flows the verifier sees (robustness analysis)
    cc_cosine: 0.8         # FlowBotHD CC: keep proposals with cosine > this to the last successful pull
    cc_max_resamples: 2    # FlowBotHD CC: re-sample rounds (N samples each) before acting unfiltered (paper 50;
                           # each round ~0.25 CPU-s at N 10: 5 rounds made flowbothd_cc 11.7 CPU-s/episode, 1/4 of the stage)
    cc_min_move: 0.01      # FlowBotHD: a pull counts as successful only if the contact point moved > this (m)
    switch_threshold: 0.2  # FlowBotHD switch-grasp: re-grasp when ||best flow|| - ||flow at held point|| > this
    hd_history_len: 1      # FlowBotHD's diffuser: the conditional generator given the last K steps
    cfg_scale: null        # conditional generator guidance scale; null = the checkpoint's (cond_generator.model.guidance_scale)
    cg_scale: 1.0          # classifier guidance scale (verifier gradient, App. E.5)
    device: auto           # auto (CUDA when available) | cpu | cuda

# The paper's analyses (stage `analysis`; have/eval/analysis.py). Episodes use the evaluation's
# policies (evaluate.policy, verifier.samples, env) with one PolicyConfig field varied per sweep,
# on a small object subset. Measured at these defaults (2 workers, machine shared with a running
# `dvc repro evaluate`, load 2-4): 143 distinct episodes, 600 CPU-s, 8.3 min wall (doors 146 s,
# fullset 111 s, heldout 211 s, timing 13 s, valid rate 9 s); ~5.5 min expected on 2 idle cores.
# Per episode ~2 CPU-s (cond_diffusion) to ~7 CPU-s (HAVE, N = 10, failing: 20 steps).
# guidance / generators (on `task`'s sweep objects) and the capacity test row (held-out test, 1 object
# per category) run their policies here when the evaluation file lacks one (evaluate.policies has no
# classifier_guidance / have_cond / have_small / have_big): +49 episodes (doors 16, 52 CPU-s; heldout
# 33, ~180 CPU-s), ~830 CPU-s in all, ~7.5 min expected on 2 idle cores (analysis.json `sources`).
analysis:
  seed: 0                     # root seed of the episodes, the valid-rate draws and the timing inputs
  task: doors                 # task of the N / K / noise / CFG sweeps (its test split; paper: every task)
  analyses: [n_sweep, k_sweep, noise, valid_rate, cfg_sweep, guidance, generators, overfitting, capacity]  # which to run
  n_grid: [1, 5, 10]          # N of the N-sweep episodes, have vs oracle_verifier: 24 episodes (paper Fig. 5: 1..50)
  timing_n_grid: [1, 2, 5, 10, 20, 30, 50]  # N of the decision-time curve, no episodes (13 s; N=30: generator 0.80 s, verifier 0.01 s)
  k_grid: [1, 3, 0]           # max history K given to the verifier, 0 = all; 8 new episodes (paper: 1, 5, 10, ..., all)
  noise_grid: [0.0, 0.02, 0.05]  # std (m) of noise on every observation-flow vector; 20 new episodes (paper: GT vs DELTA flow)
  cfg_grid: [0.0, 0.5, 1.0, 1.5, 2.0]  # CFG scales of cond_diffusion: 20 cheap episodes (paper App. E.6: best 0.5 or 1.0)
  trials: 1                   # episodes per (object, joint) per grid point (evaluation / paper: 5)
  bootstrap: 1000             # resamples of the sweeps' 95% intervals over objects (whiskers of their figures)
  steps: 20                   # step budget per analysis episode (evaluation / paper: 30; the overfitting / capacity train values use it, analysis.json records both budgets)
  sweep_objects: 1            # sweep-task test objects per category (doors: per opening mode, 4 doors), first by id; 0 = all (8)
  max_objects_per_category: 1 # train objects per category (doors: per mode) for overfitting / capacity: 23 + 14 + 6 + 28 episodes; 0 = all
  overfit_tasks: [fullset, heldout, doors]  # columns of the overfitting table run here (its Uneven column comes from evaluate@uneven)
  timing_repeats: 3           # timed runs per N (median, after one warm-up)
  timing_history: 5           # history steps given to the verifier when timing (paper: 5)
  valid_samples_per_mode: 20  # actions sampled per door mode (paper: 20 per mode, 80 in all)
  valid_histories: 24         # failure histories per door geometry and history length (24 = every 3-mode sequence once); 144 scorings, 9 s
  valid_sampler: distinct     # per-mode actions: "distinct" (drawn by GT flow magnitude among the points whose action opens
                              # its own mode's door only) | "flow_weighted" (the same draw over the whole part) | "gt_top" (largest flow)

# Uneven-object pick-up (paper Sec. 6.2, App. E.1; docs/uneven.md): objects of unknown centre of mass
# lifted by a spatula. Stage `uneven_assets` builds the sets and lifts each object once at its CoM
# and once a quarter length away (117 objects, ~4 s).
uneven:
  objects:
    seed: 0                     # root seed of the unseen set's sizes, shapes and centres of mass
    rod_size: [1.0, 0.04, 0.02] # ambiguous rods: length, width, height (m)
    rod_mass: 1.0               # kg, every object
    rod_alphas: [-0.8, -0.7, -0.6, -0.5, -0.4, -0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
                                # one rod per alpha, CoM at alpha * L / 2 (paper: these 17)
    unseen_counts: {rod: 40, complex_bookmark: 20, irregular_bookmark: 20, knife: 20}  # the unseen set (paper: these)
    length_range: [0.4, 1.0]    # unseen objects' length ~ U (m)
    rod_width_range: [0.02, 0.05]  # unseen rods' width ~ U; height ~ U(0.5, 1) x width
    com_margin: 0.05            # unseen CoM along the length ~ U(+-(0.45 L - com_margin))
  env:
    points: 512                 # points per observation
    image_size: 128             # depth/segmentation image side (px): ~1.4 cm per pixel along a 1 m rod
    time_step: 0.004166666666666667  # physics tick (s), 1/240
    gravity: 9.81               # m/s^2
    support_at: 0.45            # supports centred at +-support_at x L under the object
    support_size: [0.04, 0.2, 0.1]   # each support box (m)
    friction: 0.8               # lateral friction of object, supports and spatula
    spatula_size: [0.06, 0.2, 0.008] # plate (m): along the object (a lift within half of it from the CoM stays level), across, thick
    lift_height: 0.06           # m the spatula rises
    lift_speed: 0.2             # m/s (0.1 with 60 settle ticks gives the same outcomes at 1.6x the cost)
    settle_steps: 30            # ticks held at the top before the outcome is read
    max_force: 2000.0           # N the spatula's drive may apply
    tilt_threshold: 0.01        # rad: a lift tilting more fails (paper Sec. 6.2)
    rise_threshold: 0.01        # m: a lift raising the CoM less fails (paper Sec. 6.2)
    top_k: 1                    # lift points per action (one lift: only the first is used)
    camera:
      radius_range: [1.6, 2.0]        # random data views: radius ~ U (m)
      azimuth_range_deg: [-20.0, 20.0]  # azimuth ~ U (0 = beside the object, which lies along x)
      elevation_range_deg: [35.0, 60.0] # elevation ~ U
      fixed_radius: 1.8               # evaluation viewpoint
      fixed_azimuth_deg: 0.0
      fixed_elevation_deg: 45.0
      target_offset: [0.0, 0.0, 0.0]  # look-at = middle of the object's top + this
      fov_deg: 40.0
      near: 0.1
      far: 10.0
  analysis:                     # stage analysis_uneven (paper Fig. 4): every rod episode is counted; the figure shows one
    policies: [cond_diffusion, have_cond]  # panels of the figure, side by side
    example: rod_a+0.3          # the rod episode drawn, fixed in advance (not chosen by its outcome)
    trial: 0

# Hierarchical sub-goal verification on robosuite (paper App. "Generation-Verification for Hierarchical
# Policy Learning"; docs/hierarchical.md; code: have/hier). Tasks: square_d2, nut_assembly_d0, threading_d2.
hier:
  demos:                   # stage hier_demos@{task}: scripted demos, successful episodes only (have/hier/demos.py)
    seed: 0                # root seed; attempt i resets the env with derive_seed(seed, task, i)
    episodes: 20           # successful demos kept per task (paper scale: MimicGen's 1000)
    max_attempts: 40       # scripted attempts allowed per task to reach `episodes` (the stage fails below)
    max_steps: 800         # control steps (20 Hz) per scripted episode
    scene_points: 512      # points of the scene cloud (the task objects), sampled once on their geoms
    gripper_points: 128    # points of the gripper cloud (hand and fingers)
  generator:               # TAX3D-like sub-goal generator (have/models/subgoal.py; paper: TAX3D's sizes; CPU defaults)
    scene_points: 128      # scene points it sees (a fixed subset of the demo cloud)
    gripper_points: 32     # gripper points whose displacement to the sub-goal is generated
    radius: 0.06           # m, PointNet++ ball-query radius
    feat_dim: 64           # per-point PointNet++ features into the DiT
    hidden: 64             # DiT hidden size
    depth: 3               # DiT blocks
    heads: 4               # DiT heads
    mlp_ratio: 4.0         # DiT MLP width / hidden
    diffusion_steps: 100   # training diffusion steps, linear betas
    sample_steps: 10       # DDIM steps per sample
    disp_scale: 0.2        # m; displacements / this before diffusion (about unit size)
    clip_x0: 3.0           # clamp the x0 estimate at each DDIM step (disp_scale units: 0.6 m per axis)
  verifier:                # sub-goal verifier: PointNet++ classifier of (scene, gripper, candidate)
    scene_points: 128      # as hier.generator
    gripper_points: 32     # as hier.generator
    radius: 0.06           # m, ball-query radius
    width: 64              # PointNet++ widths
    hidden: 64             # classifier MLP width
  low_level:               # DP3-like low level: point clouds -> action chunks (have/models/chunk_policy.py; CPU sizes)
    scene_points: 128      # as hier.generator
    gripper_points: 32     # as hier.generator
    radius: 0.06           # m, ball-query radius
    width: 64              # PointNet++ widths (the observation embedding is twice this)
    hidden: 256            # denoiser MLP width
    depth: 3               # denoiser residual blocks
    horizon: 16            # actions per chunk (DP3: 16)
    obs_steps: 2           # observation frames seen (DP3: 2)
    action_steps: 8        # actions executed per chunk before the next (DP3: 8)
    action_dim: 7          # OSC_POSE delta + gripper
    diffusion_steps: 100   # training diffusion steps, linear betas
    sample_steps: 10       # DDIM steps per chunk (DP3: 10)
  train:                   # stage hier_train@{task}: the models, once per training seed
    seeds: [0, 1, 2]       # training seeds (the table: mean +- std over them, as the paper)
    stride: 2              # every stride-th step of a train demo is an example
    generator_epochs: 8    # passes over the examples (4: sub-goals ~1.8x farther off, docs/hierarchical.md)
    verifier_epochs: 4     # passes (two examples per step: the sub-goal and a negative; 2: chance on some seeds)
    low_level_epochs: 4    # passes, the DP3-like low level (0 = not trained: no _dp3 rows)
    batch_size: 16         # examples per optimiser step
    lr: 1.0e-3             # AdamW
    weight_decay: 1.0e-5   # AdamW
    negative_translation: 0.03  # m, std of a negative's shift (per axis; half along z)
    negative_yaw: 0.4      # rad, std of a negative's turn about the vertical
    other_frame_prob: 0.5  # P(a negative is the gripper at another critical frame of the demo)
    subgoal_every: 0       # sub-goals at the gripper's switches and also every this many steps (0 = the switches only)
    augment_shift: 0.1     # m: train examples' scene and sub-goal moved together by U(-this, this) in x, y (0 = off)
    augment_yaw: 0.5       # rad: and turned together about the vertical by U(-this, this)
    threads: 1             # torch threads per training process
  eval:                    # stage hier_eval@{task}: the closed loop (docs/hierarchical.md, "Evaluation")
    seed: 0                # root seed of the initial states (shared by every policy and training seed)
    episodes: 4            # episodes per (policy, training seed), goal-reaching rows; oracle_subgoals: once per state
    dp3_episodes: 1        # the same for the _dp3 rows (its first initial states; each costs ~3x a goal-reaching one)
    samples: 5             # sub-goals per decision for tax3d_verifier (paper: 5; tax3d: 1)
    max_subgoals: 8        # decisions per episode (goal-reaching low level; the DP3-like one decides every chunk)
    max_steps: 800         # control steps per episode (600 cut 2 of 4 Nut Assembly episodes of the demo sub-goals)
    # table rows: goal-reaching low level (tax3d, tax3d_verifier; oracle_subgoals: the demo script's own
    # sub-goals), DP3-like learned low level (tax3d_dp3, tax3d_verifier_dp3)
    policies: [tax3d, tax3d_verifier, oracle_subgoals, tax3d_dp3, tax3d_verifier_dp3]
    oracle_every: 0        # oracle_subgoals: also the demo's frame every this many steps (0 = switch frames only;
                           # 20: the low level finishes most episodes, docs/hierarchical.md)
    headline_low_level: reach  # whose rows the summary's headline numbers are: reach (goal-reaching) | dp3
