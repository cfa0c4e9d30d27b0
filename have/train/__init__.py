"""Training: a reusable loop (AdamW, atomic weights_only checkpoints, resume, DDP under torchrun)
and validation metrics.

* :mod:`have.train.loop` ``TrainConfig``, ``train(model, train_ds, val_ds, cfg, ckpt_path, log_fn)``.
* :mod:`have.train.metrics` cosine error and winner-take-all over K samples.
* :mod:`have.train.toy` a synthetic 3DAF dataset and a tiny training entry (smoke / DDP tests).
* :mod:`have.train.generator_stage` the generator-type training stages' library side (model and
  data building, the checkpoint record, rank handling under torchrun);
  :mod:`have.train.generator_eval` their evaluation; :mod:`have.train.verifier_train` /
  :mod:`have.train.verifier_eval` the verifiers' training with early stopping and its metrics.
"""

from have.train.loop import TrainConfig, derive_seed, load_checkpoint, to_device, train, write_history_csv
from have.train.metrics import cosine_error, wta_cosine_error, wta_cosine_error_batch

__all__ = [
    "TrainConfig",
    "train",
    "load_checkpoint",
    "write_history_csv",
    "to_device",
    "derive_seed",
    "cosine_error",
    "wta_cosine_error",
    "wta_cosine_error_batch",
]
