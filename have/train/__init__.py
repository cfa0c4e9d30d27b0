"""Training: a reusable loop (AdamW, atomic weights_only checkpoints, resume, DDP under torchrun)
and the training stages' library side (the flow metrics they report: :mod:`have.models.flow_metrics`).

* :mod:`have.train.loop` ``TrainConfig``, ``train(model, train_ds, val_ds, cfg, ckpt_path, log_fn)``.
* :mod:`have.train.toy` a synthetic 3DAF dataset and a tiny training entry (smoke / DDP tests).
* :mod:`have.train.generator_stage` the generator-type training stages' library side (model and
  data building, the checkpoint record, rank handling under torchrun);
  :mod:`have.train.generator_eval` their evaluation; :mod:`have.train.verifier_train` /
  :mod:`have.train.verifier_eval` the verifiers' training with early stopping and its metrics.
* :mod:`have.train.config` the configuration dataclasses of these stages (no torch).

Import from the submodules; the package itself imports nothing, so that
:mod:`have.train.config` (which :func:`have.config.load_params` reads) does not pull in torch.
"""
