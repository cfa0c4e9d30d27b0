# The paper's scale as overrides of params.yaml (docs/paper_scale.md lists each key with its source).
# `have plan --overrides docs/paper_scale.yaml` validates the merged set and estimates what it costs;
# tests/test_plan.py checks that it parses. Mappings merge key by key into params.yaml; an empty
# mapping ({}) replaces the entry (here: the CPU defaults' per-task extras of the doors data and trainings).
env: {points: 1200}
dataset:
  verifier: {trajectories_per_joint: 200, gt_last_prob: 0.5}
  verifier_overrides: {doors: {}}
generator:
  model: {points: 1200, encoder: paper, feat_dim: 128, hidden: 128, depth: 5, heads: 4, sampler: ddpm}
  train: {epochs: 400, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-5, threads: 0, device: cuda}
  data: {min_epoch_examples: 0}
  eval: {wta_ks: [1, 2, 5, 10, 20], wta_examples: 0, success_trials: 5}
cond_generator:
  model: {points: 1200, encoder: paper, feat_dim: 128, hidden: 128, depth: 5, heads: 4, sampler: ddpm,
          hist_encoder: paper, hist_dim: 128, hist_layers: 4, hist_heads: 4, hist_ff: 256, history_len: 0}
  train: {epochs: 400, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-5, threads: 0, device: cuda}
  data: {min_epoch_examples: 0, history_prefixes: 0}
  eval: {wta_ks: [1, 2, 5, 10, 20], wta_examples: 0, success_trials: 5}
flowbot3d:
  model: {points: 1200, encoder: paper, feat_dim: 128}
  train: {epochs: 400, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-5, threads: 0, device: cuda}
  data: {min_epoch_examples: 0}
  eval: {wta_examples: 0, success_trials: 5}
verifier:
  samples: 30
  model: {d_model: 128, layers: 4, heads: 4, ffn: 256, pn_k: [32, 32], pn_ratios: [0.2, 0.25],
          pn_sa_mlps: [[64, 64, 128], [128, 128, 256]], pn_global_mlp: [256, 512]}
  train: {points: 0, max_history: 0, proposals: 0, epochs: 50, patience: 10, steps_per_epoch: 0, batch_size: 32,
          val_examples: 0, lr: 1.0e-4, device: cuda}
  train_overrides: {doors: {}}
evaluate:
  trials: 5
  max_objects_per_category: {fullset: 0, heldout: 0, doors: 0, uneven: 0}
hier:
  demos: {episodes: 1000, max_attempts: 1500}
