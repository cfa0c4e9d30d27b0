# The HAVE pipeline. Each stage reads params.yaml through have.config and declares here exactly the
# sections it reads, so `dvc exp run -S section.key=value` re-runs only what depends on it.
# Output paths live here only; stage scripts receive them as arguments.
stages:
  theory:
    cmd: >-
      python -m stages.theory --figures reports/figures/theory --tables reports/tables/theory
      --metrics metrics/theory.json
    deps:
      - stages/theory.py
      - have/theory.py
      - have/reporting/theory_report.py
      - have/executor.py
      - have/io.py
    params:
      - theory
    outs:
      - reports/figures/theory
      - reports/tables/theory
    metrics:
      - metrics/theory.json:
          cache: false

  assets:
    cmd: python -m stages.assets --out data/assets --metrics metrics/assets.json
    deps:
      - stages/assets.py
      - have/sim
      - have/executor.py
      - have/io.py
    params:
      - assets
      - env
      - oracle
    outs:
      - data/assets
    metrics:
      - metrics/assets.json:
          cache: false

  # Training data, one folder of HDF5 shards per task (schema: have/data/schema.py). The shard
  # folders persist across runs so that a killed run resumes: every shard records the params, the
  # assets' and the generating code's hashes, and a shard that does not match is rebuilt.
  dataset_generator:
    foreach: [fullset, heldout, doors]
    do:
      cmd: >-
        python -m stages.dataset --kind generator --task ${item} --assets data/assets
        --out data/datasets/generator/${item} --figures reports/figures/dataset_generator_${item}
        --metrics metrics/dataset_generator_${item}.json
      deps:
        - stages/dataset.py
        - have/data/generator_data.py
        - have/data/verifier_data.py
        - have/data/schema.py
        - have/data/shards.py
        - have/data/config.py
        - have/data/stage.py
        - have/sim
        - have/executor.py
        - have/io.py
        - data/assets
      params:
        - dataset.splits
        - dataset.generator
        - env
      outs:
        - data/datasets/generator/${item}:
            persist: true
        - reports/figures/dataset_generator_${item}
      metrics:
        - metrics/dataset_generator_${item}.json:
            cache: false

  dataset_verifier:
    foreach: [fullset, heldout, doors]
    do:
      cmd: >-
        python -m stages.dataset --kind verifier --task ${item} --assets data/assets
        --out data/datasets/verifier/${item} --figures reports/figures/dataset_verifier_${item}
        --metrics metrics/dataset_verifier_${item}.json
      deps:
        - stages/dataset.py
        - have/data/generator_data.py
        - have/data/verifier_data.py
        - have/data/schema.py
        - have/data/shards.py
        - have/data/config.py
        - have/data/stage.py
        - have/sim
        - have/executor.py
        - have/io.py
        - data/assets
      params:
        - dataset.splits
        - dataset.verifier
        - dataset.verifier_overrides.${item}
        - env
      outs:
        - data/datasets/verifier/${item}:
            persist: true
        - reports/figures/dataset_verifier_${item}
      metrics:
        - metrics/dataset_verifier_${item}.json:
            cache: false

  # Verifier trainings, one stage per task training every variant of verifier.variants in parallel
  # through the executor (one folder, one history CSV and one MLflow run per variant).
  # <variant>/checkpoint.pt (last epoch) and model.pt (best epoch) persist so that a killed run
  # resumes and an unchanged variant is not retrained; a checkpoint written with other
  # verifier.model / verifier.train settings is started over.
  train_verifier:
    foreach: [fullset, heldout, doors]
    do:
      cmd: >-
        python -m stages.train_verifier --task ${item} --data data/datasets/verifier/${item}
        --out models/verifier/${item} --metrics metrics/train_verifier_${item}.json
        --history metrics/train_verifier_${item}_history
      deps:
        - stages/train_verifier.py
        - have/models/configs.py
        - have/models/verifier.py
        - have/models/verifier_base.py
        - have/models/verifier_vanilla.py
        - have/models/action_field.py
        - have/nn
        - have/data/datasets.py
        - have/data/batch.py
        - have/executor.py
        - have/train/loop.py
        - have/train/config.py
        - have/train/verifier_train.py
        - have/train/verifier_stage.py
        - have/train/verifier_eval.py
        - have/data/schema.py
        - have/data/shards.py
        - have/io.py
        - have/models/cond_generator.py
        - have/models/generator.py
        - have/sim/objects.py
        - have/train/metrics.py
        - data/datasets/verifier/${item}
      params:
        - verifier.model
        - verifier.train
        - verifier.train_overrides.${item}
        - verifier.variants
      outs:
        - models/verifier/${item}:
            persist: true
      metrics:
        - metrics/train_verifier_${item}.json:
            cache: false
      plots:
        - metrics/train_verifier_${item}_history:
            cache: false
            x: epoch
            y: val_loss

  # The variant-loss table (test split, histories with a failure) and its figure.
  verifier_summary:
    cmd: >-
      python -m stages.verifier_summary --metrics-dir metrics --tasks fullset heldout doors
      --table reports/tables/verifier/variants.tex --figure reports/figures/verifier/variants.png
      --metrics metrics/verifier_summary.json
    deps:
      - stages/verifier_summary.py
      - have/reporting/verifier_report.py
      - have/executor.py
      - have/io.py
      - metrics/train_verifier_fullset.json
      - metrics/train_verifier_heldout.json
      - metrics/train_verifier_doors.json
    params:
      - verifier.variants
    outs:
      - reports/tables/verifier
      - reports/figures/verifier
    metrics:
      - metrics/verifier_summary.json:
          cache: false

  # Closed-loop evaluation: every policy of evaluate.policies.<task> on the task's test objects, in
  # parallel through the executor. Declares verifier.samples, env and evaluate only (not verifier.model /
  # verifier.train / generator), so `-S verifier.samples=30` re-runs evaluation, analysis and report alone.
  # Code deps list the policy modules, not have/eval as a whole (the analysis code does not re-run this).
  evaluate:
    foreach: [fullset, heldout, doors]
    do:
      cmd: >-
        python -m stages.evaluate --task ${item} --assets data/assets --models models
        --episodes reports/eval/episodes_${item}.csv --metrics metrics/eval_${item}.json
        --figures reports/figures/eval_${item}
      deps:
        - stages/evaluate.py
        - have/eval/__init__.py
        - have/eval/policy.py
        - have/eval/policies.py
        - have/eval/scoring.py
        - have/eval/models.py
        - have/eval/flow_estimate.py
        - have/eval/guidance.py
        - have/eval/rollout.py
        - have/eval/metrics.py
        - have/eval/config.py
        - have/eval/outputs.py
        - have/executor.py
        - have/sim
        - have/models
        - have/nn
        - have/train/config.py
        - have/data/batch.py
        - have/io.py
        - have/train/loop.py
        - have/train/metrics.py
        - data/assets
        - models/generator/${item}/checkpoint.pt
        - models/cond_generator/${item}/checkpoint.pt
        - models/flowbot3d/${item}/checkpoint.pt
        - models/verifier/${item}
      params:
        - verifier.samples
        - env
        - evaluate
      outs:
        - reports/eval/episodes_${item}.csv
        - reports/figures/eval_${item}
      metrics:
        - metrics/eval_${item}.json:
            cache: false

  # Generator-type models, one script (stages/train_generator.py --model ...): train (AdamW, have.train.loop),
  # then evaluate (have.train.generator_eval: WTA error vs K, one-step success per category in simulation,
  # door mode coverage). The checkpoint and its record (checkpoint.json) persist so that a killed run
  # resumes; a checkpoint made with other model / optimisation / data settings is started over.
  train_generator:
    foreach: [fullset, heldout, doors]
    do:
      cmd: >-
        python -m stages.train_generator --model generator --task ${item}
        --data data/datasets/generator/${item} --assets data/assets
        --ckpt models/generator/${item}/checkpoint.pt --history metrics/train_generator_${item}_history.csv
        --metrics metrics/train_generator_${item}.json --figures reports/figures/train_generator_${item}
      deps:
        - stages/train_generator.py
        - have/train/generator_stage.py
        - have/models/configs.py
        - have/models/generator.py
        - have/models/flow_action.py
        - have/nn
        - have/train/loop.py
        - have/train/config.py
        - have/train/metrics.py
        - have/train/generator_eval.py
        - have/data/datasets.py
        - have/sim
        - have/data/batch.py
        - have/data/schema.py
        - have/data/shards.py
        - have/executor.py
        - have/io.py
        - have/models/cond_generator.py
        - have/models/flowbot3d.py
        - data/datasets/generator/${item}
        - data/assets
      params:
        - generator
        - env
      outs:
        - models/generator/${item}/checkpoint.pt:
            persist: true
        - models/generator/${item}/checkpoint.json:
            persist: true
        - reports/figures/train_generator_${item}
      metrics:
        - metrics/train_generator_${item}.json:
            cache: false
      plots:
        - metrics/train_generator_${item}_history.csv:
            cache: false
            x: epoch
            y: train_loss

  train_cond_generator:
    foreach: [fullset, heldout, doors]
    do:
      cmd: >-
        python -m stages.train_generator --model cond_generator --task ${item}
        --data data/datasets/verifier/${item} --assets data/assets
        --ckpt models/cond_generator/${item}/checkpoint.pt --history metrics/train_cond_generator_${item}_history.csv
        --metrics metrics/train_cond_generator_${item}.json --figures reports/figures/train_cond_generator_${item}
      deps:
        - stages/train_generator.py
        - have/train/generator_stage.py
        - have/models/configs.py
        - have/models/generator.py
        - have/models/cond_generator.py
        - have/models/flow_action.py
        - have/nn
        - have/train/loop.py
        - have/train/config.py
        - have/train/metrics.py
        - have/train/generator_eval.py
        - have/data/datasets.py
        - have/sim
        - have/data/batch.py
        - have/data/schema.py
        - have/data/shards.py
        - have/executor.py
        - have/io.py
        - have/models/flowbot3d.py
        - data/datasets/verifier/${item}
        - data/assets
      params:
        - cond_generator
        - env
      outs:
        - models/cond_generator/${item}/checkpoint.pt:
            persist: true
        - models/cond_generator/${item}/checkpoint.json:
            persist: true
        - reports/figures/train_cond_generator_${item}
      metrics:
        - metrics/train_cond_generator_${item}.json:
            cache: false
      plots:
        - metrics/train_cond_generator_${item}_history.csv:
            cache: false
            x: epoch
            y: train_loss

  train_flowbot3d:
    foreach: [fullset, heldout, doors]
    do:
      cmd: >-
        python -m stages.train_generator --model flowbot3d --task ${item}
        --data data/datasets/generator/${item} --assets data/assets
        --ckpt models/flowbot3d/${item}/checkpoint.pt --history metrics/train_flowbot3d_${item}_history.csv
        --metrics metrics/train_flowbot3d_${item}.json --figures reports/figures/train_flowbot3d_${item}
      deps:
        - stages/train_generator.py
        - have/train/generator_stage.py
        - have/models/configs.py
        - have/models/generator.py
        - have/models/flowbot3d.py
        - have/models/flow_action.py
        - have/nn
        - have/train/loop.py
        - have/train/config.py
        - have/train/metrics.py
        - have/train/generator_eval.py
        - have/data/datasets.py
        - have/sim
        - have/data/batch.py
        - have/data/schema.py
        - have/data/shards.py
        - have/executor.py
        - have/io.py
        - have/models/cond_generator.py
        - data/datasets/generator/${item}
        - data/assets
      params:
        - flowbot3d
        - env
      outs:
        - models/flowbot3d/${item}/checkpoint.pt:
            persist: true
        - models/flowbot3d/${item}/checkpoint.json:
            persist: true
        - reports/figures/train_flowbot3d_${item}
      metrics:
        - metrics/train_flowbot3d_${item}.json:
            cache: false
      plots:
        - metrics/train_flowbot3d_${item}_history.csv:
            cache: false
            x: epoch
            y: train_loss

  # The paper's analyses (have/eval/analysis.py): N / K / noise / CFG sweeps on analysis.task, the
  # doors failure-history valid rate, overfitting and capacity (episodes on train objects), and the
  # comparisons read from the evaluation files. Deps list every checkpoint any analysis.task can load.
  analysis:
    cmd: >-
      python -m stages.analysis --assets data/assets --models models --eval-metrics metrics
      --metrics metrics/analysis.json --figures reports/figures/analysis
    deps:
      - stages/analysis.py
      - have/eval
      - have/executor.py
      - have/sim
      - have/models
      - have/nn
      - have/train/config.py
      - have/data/batch.py
      - have/io.py
      - have/train/loop.py
      - have/train/metrics.py
      - data/assets
      - models/generator/fullset/checkpoint.pt
      - models/generator/heldout/checkpoint.pt
      - models/generator/doors/checkpoint.pt
      - models/cond_generator/fullset/checkpoint.pt
      - models/cond_generator/heldout/checkpoint.pt
      - models/cond_generator/doors/checkpoint.pt
      - models/verifier/fullset
      - models/verifier/heldout
      - models/verifier/doors
      - metrics/eval_fullset.json
      - metrics/eval_heldout.json
      - metrics/eval_doors.json
    params:
      - analysis
      - verifier.samples
      - env
      - evaluate.policy
    outs:
      - reports/figures/analysis
    metrics:
      - metrics/analysis.json:
          cache: false

  report:
    cmd: >-
      python -m stages.report --reports reports --readme reports/README.md --latex reports/tables.tex
      --eval metrics/eval_fullset.json metrics/eval_heldout.json metrics/eval_doors.json
      --analysis metrics/analysis.json --eval-tables reports/tables/eval --eval-figures reports/figures/eval
    deps:
      - stages/report.py
      - have/reporting/report.py
      - have/reporting/eval_report.py
      - have/eval/outputs.py
      - have/io.py
      - metrics/eval_fullset.json
      - metrics/eval_heldout.json
      - metrics/eval_doors.json
      - metrics/analysis.json
      - reports/figures/eval_fullset
      - reports/figures/eval_heldout
      - reports/figures/eval_doors
      - reports/figures/analysis
      - reports/figures/theory
      - reports/tables/theory
      - reports/figures/dataset_generator_fullset
      - reports/figures/dataset_generator_heldout
      - reports/figures/dataset_generator_doors
      - reports/figures/dataset_verifier_fullset
      - reports/figures/dataset_verifier_heldout
      - reports/figures/dataset_verifier_doors
      - reports/tables/verifier
      - reports/figures/verifier
      - reports/figures/train_generator_fullset
      - reports/figures/train_generator_heldout
      - reports/figures/train_generator_doors
      - reports/figures/train_cond_generator_fullset
      - reports/figures/train_cond_generator_heldout
      - reports/figures/train_cond_generator_doors
      - reports/figures/train_flowbot3d_fullset
      - reports/figures/train_flowbot3d_heldout
      - reports/figures/train_flowbot3d_doors
    outs:
      - reports/tables/eval
      - reports/figures/eval
      - reports/README.md:
          cache: false
      - reports/tables.tex:
          cache: false
