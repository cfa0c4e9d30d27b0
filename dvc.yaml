# The HAVE pipeline. Each stage reads params.yaml through have.config and declares here exactly the
# sections it reads, so `dvc exp run -S section.key=value` re-runs only what depends on it.
# Output paths live here only; stage scripts receive them as arguments.
# The per-task stages run over `tasks` (have.parsing.TASKS): each task's asset folder and the params
# section of its environment (the pick-up task has its own objects and simulator; docs/uneven.md).
vars:
  - tasks:
      fullset: {assets: data/assets, env: env}
      heldout: {assets: data/assets, env: env}
      doors: {assets: data/assets, env: env}
      uneven: {assets: data/uneven_assets, env: uneven.env}
  # The hierarchical robosuite tasks (have.hier.config.HIER_TASKS; docs/hierarchical.md).
  - hier_tasks: [square_d2, nut_assembly_d0, threading_d2]
stages:
  # The whole params file validated on every `dvc repro` / `dvc exp run` (always changed, no outputs,
  # so nothing re-runs because of it): a typo or a bad value in a section whose stages are up to date
  # fails here, naming the key, instead of passing unnoticed until one of its stages runs.
  check_params:
    cmd: python -m stages.check_params
    always_changed: true

  theory:
    cmd: >-
      python -m stages.theory --figures reports/figures/theory --tables reports/tables/theory
      --metrics metrics/theory.json
    deps:
      - stages/theory.py
      - have/theory.py
      - have/reporting/theory_stage.py
      - have/reporting/theory_report.py
      - have/executor.py
      - have/io.py
    params:
      - theory
    outs:
      - reports/figures/theory
      - reports/tables/theory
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
      - metrics/assets.json:
          cache: false

  # Uneven-object pick-up (docs/uneven.md): the rod set and the unseen set, each object lifted once at
  # its centre of mass and once beside it.
  hier_demos:
    foreach: ${hier_tasks}
    do:
      cmd: >-
        python -m stages.hier_demos --task ${item} --out data/hier/demos/${item}.hdf5
        --metrics metrics/hier_demos_${item}.json
      deps:
        - stages/hier_demos.py
        - have/hier/tasks.py
        - have/hier/objects.py
        - have/hier/scripted.py
        - have/hier/clouds.py
        - have/hier/demos.py
        - have/executor.py
        - have/io.py
      params:
        - hier.demos
      outs:
        - data/hier/demos/${item}.hdf5
        - metrics/hier_demos_${item}.json:
            cache: false

  hier_train:
    foreach: ${hier_tasks}
    do:
      cmd: >-
        python -m stages.hier_train --task ${item} --demos data/hier/demos/${item}.hdf5
        --out models/hier/${item} --metrics metrics/hier_train_${item}.json
      deps:
        - stages/hier_train.py
        - have/train/hier_train.py
        - have/train/loop.py
        - have/train/config.py
        - have/models/subgoal.py
        - have/models/chunk_policy.py
        - have/models/configs.py
        - have/nn
        - have/hier
        - have/executor.py
        - have/io.py
        - data/hier/demos/${item}.hdf5
      params:
        - hier.generator
        - hier.verifier
        - hier.low_level
        - hier.train
      outs:
        - models/hier/${item}
        - metrics/hier_train_${item}.json:
            cache: false

  hier_eval:
    foreach: ${hier_tasks}
    do:
      cmd: python -m stages.hier_eval --task ${item} --models models/hier/${item} --metrics metrics/hier_eval_${item}.json
      deps:
        - stages/hier_eval.py
        - have/eval/hier_eval.py
        - have/eval/metrics.py
        - have/hier
        - have/train/hier_train.py
        - have/train/loop.py
        - have/train/config.py
        - have/models/subgoal.py
        - have/models/chunk_policy.py
        - have/models/configs.py
        - have/nn
        - have/executor.py
        - have/io.py
        - models/hier/${item}
      params:
        - hier.demos
        - hier.eval
        - hier.train.seeds
      outs:
        - metrics/hier_eval_${item}.json:
            cache: false

  uneven_assets:
    cmd: python -m stages.uneven_assets --out data/uneven_assets --metrics metrics/uneven_assets.json
    deps:
      - stages/uneven_assets.py
      - have/uneven
      - have/sim
      - have/executor.py
      - have/io.py
    params:
      - uneven.objects
      - uneven.env
    outs:
      - data/uneven_assets
      - metrics/uneven_assets.json:
          cache: false

  # Training data, one folder of HDF5 shards per task (schema: have/data/schema.py). The shard
  # folders persist across runs so that a killed run resumes: every shard records the params, the
  # assets' and the generating code's hashes, and a shard that does not match is rebuilt.
  dataset_generator:
    foreach: ${tasks}
    do:
      cmd: >-
        python -m stages.dataset --kind generator --task ${key} --assets ${item.assets}
        --out data/datasets/generator/${key} --figures reports/figures/dataset_generator_${key}
        --metrics metrics/dataset_generator_${key}.json
      deps:
        - stages/dataset.py
        - have/data/generator_data.py
        - have/data/verifier_data.py
        - have/data/schema.py
        - have/data/shards.py
        - have/data/config.py
        - have/data/stage.py
        - have/sim
        - have/data/lift_data.py
        - have/envs.py
        - have/uneven
        - have/executor.py
        - have/io.py
        - ${item.assets}
      params:
        - dataset.splits
        - dataset.generator
        - ${item.env}
      outs:
        - data/datasets/generator/${key}:
            persist: true
        - reports/figures/dataset_generator_${key}
        - metrics/dataset_generator_${key}.json:
            cache: false

  dataset_verifier:
    foreach: ${tasks}
    do:
      cmd: >-
        python -m stages.dataset --kind verifier --task ${key} --assets ${item.assets}
        --out data/datasets/verifier/${key} --figures reports/figures/dataset_verifier_${key}
        --metrics metrics/dataset_verifier_${key}.json
      deps:
        - stages/dataset.py
        - have/data/generator_data.py
        - have/data/verifier_data.py
        - have/data/schema.py
        - have/data/shards.py
        - have/data/config.py
        - have/data/stage.py
        - have/sim
        - have/data/lift_data.py
        - have/envs.py
        - have/uneven
        - have/executor.py
        - have/io.py
        - ${item.assets}
      params:
        - dataset.splits
        - dataset.verifier
        - dataset.verifier_overrides.${key}
        - ${item.env}
      outs:
        - data/datasets/verifier/${key}:
            persist: true
        - reports/figures/dataset_verifier_${key}
        - metrics/dataset_verifier_${key}.json:
            cache: false

  # Verifier trainings, one stage per task training every variant of verifier.variants in parallel
  # through the executor (one folder, one history CSV and one MLflow run per variant).
  # <variant>/checkpoint.pt (last epoch) and model.pt (best epoch) persist so that a killed run
  # resumes and an unchanged variant is not retrained; a checkpoint written with other
  # verifier.model / verifier.train settings is started over.
  train_verifier:
    foreach: ${tasks}
    do:
      cmd: >-
        python -m stages.train_verifier --task ${key} --data data/datasets/verifier/${key}
        --out models/verifier/${key} --metrics metrics/train_verifier_${key}.json
        --history metrics/train_verifier_${key}_history
      deps:
        - stages/train_verifier.py
        - have/models/configs.py
        - have/models/verifier.py
        - have/models/verifier_base.py
        - have/models/verifier_vanilla.py
        - have/models/action_field.py
        - have/nn
        - have/data/datasets.py
        - have/models/batch.py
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
        - have/models/flow_metrics.py
        - data/datasets/verifier/${key}
      params:
        - verifier.model
        - verifier.train
        - verifier.train_overrides.${key}
        - verifier.variants
        - verifier.task_variants.${key}
      outs:
        - models/verifier/${key}:
            persist: true
        - metrics/train_verifier_${key}.json:
            cache: false
        # one loss CSV per variant; a folder cannot be a stage plot (DVC: "file type error"),
        # so the top-level plots below read its files
        - metrics/train_verifier_${key}_history:
            cache: false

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
      - metrics/verifier_summary.json:
          cache: false

  # Closed-loop evaluation: every policy of evaluate.policies.<task> on the task's test objects, in
  # parallel through the executor. Declares verifier.samples, env and evaluate only (not verifier.model /
  # verifier.train / generator), so `-S verifier.samples=30` re-runs evaluation, analysis and report alone.
  # Code deps list the policy modules, not have/eval as a whole (the analysis code does not re-run this).
  evaluate:
    foreach: ${tasks}
    do:
      cmd: >-
        python -m stages.evaluate --task ${key} --assets ${item.assets} --models models
        --episodes reports/eval/episodes_${key}.csv --metrics metrics/eval_${key}.json
        --figures reports/figures/eval_${key}
      deps:
        - stages/evaluate.py
        - have/eval/__init__.py
        - have/eval/interface.py
        - have/eval/policies.py
        - have/eval/samplers.py
        - have/eval/flowbothd.py
        - have/eval/scoring.py
        - have/eval/model_store.py
        - have/eval/flow_estimate.py
        - have/eval/guidance.py
        - have/eval/rollout.py
        - have/eval/journal.py
        - have/eval/metrics.py
        - have/eval/config.py
        - have/eval/outputs.py
        - have/executor.py
        - have/sim
        - have/envs.py
        - have/uneven/env.py
        - have/models
        - have/nn
        - have/train/config.py
        - have/models/batch.py
        - have/io.py
        - have/train/loop.py
        - have/models/flow_metrics.py
        - ${item.assets}
        - models/generator/${key}/checkpoint.pt
        - models/cond_generator/${key}/checkpoint.pt
        - models/flowbot3d/${key}/checkpoint.pt
        - models/verifier/${key}
      params:
        - verifier.samples
        - ${item.env}
        - evaluate
      outs:
        - reports/eval/episodes_${key}.csv
        - reports/figures/eval_${key}
        - metrics/eval_${key}.json:
            cache: false

  # Generator-type models, one script (stages/train_generator.py --model ...): train (AdamW, have.train.loop),
  # then evaluate (have.train.generator_eval: WTA error vs K, one-step success per category in simulation,
  # door mode coverage). The checkpoint and its record (checkpoint.json) persist so that a killed run
  # resumes; a checkpoint made with other model / optimisation / data settings is started over.
  train_generator:
    foreach: ${tasks}
    do:
      cmd: >-
        python -m stages.train_generator --model generator --task ${key}
        --data data/datasets/generator/${key} --assets ${item.assets}
        --ckpt models/generator/${key}/checkpoint.pt --history metrics/train_generator_${key}_history.csv
        --metrics metrics/train_generator_${key}.json --figures reports/figures/train_generator_${key}
      deps:
        - stages/train_generator.py
        - have/train/generator_stage.py
        - have/models/configs.py
        - have/models/generator.py
        - have/models/flow_action.py
        - have/nn
        - have/train/loop.py
        - have/train/config.py
        - have/models/flow_metrics.py
        - have/train/generator_eval.py
        - have/data/datasets.py
        - have/sim
        - have/envs.py
        - have/uneven/env.py
        - have/models/batch.py
        - have/data/schema.py
        - have/data/shards.py
        - have/executor.py
        - have/io.py
        - have/models/cond_generator.py
        - have/models/action_field.py
        - have/models/registry.py
        - have/models/flowbot3d.py
        - data/datasets/generator/${key}
        - ${item.assets}
      params:
        - generator
        - ${item.env}
      outs:
        - models/generator/${key}/checkpoint.pt:
            persist: true
        - models/generator/${key}/checkpoint.json:
            persist: true
        - reports/figures/train_generator_${key}
        - metrics/train_generator_${key}.json:
            cache: false
        - metrics/train_generator_${key}_history.csv:  # plotted by the top-level plots (train against validation loss)
            cache: false

  train_cond_generator:
    foreach: ${tasks}
    do:
      cmd: >-
        python -m stages.train_generator --model cond_generator --task ${key}
        --data data/datasets/verifier/${key} --assets ${item.assets}
        --ckpt models/cond_generator/${key}/checkpoint.pt --history metrics/train_cond_generator_${key}_history.csv
        --metrics metrics/train_cond_generator_${key}.json --figures reports/figures/train_cond_generator_${key}
      deps:
        - stages/train_generator.py
        - have/train/generator_stage.py
        - have/models/configs.py
        - have/models/generator.py
        - have/models/cond_generator.py
        - have/models/action_field.py
        - have/models/registry.py
        - have/models/flow_action.py
        - have/nn
        - have/train/loop.py
        - have/train/config.py
        - have/models/flow_metrics.py
        - have/train/generator_eval.py
        - have/data/datasets.py
        - have/sim
        - have/envs.py
        - have/uneven/env.py
        - have/models/batch.py
        - have/data/schema.py
        - have/data/shards.py
        - have/executor.py
        - have/io.py
        - have/models/flowbot3d.py
        - data/datasets/verifier/${key}
        - ${item.assets}
      params:
        - cond_generator
        - ${item.env}
      outs:
        - models/cond_generator/${key}/checkpoint.pt:
            persist: true
        - models/cond_generator/${key}/checkpoint.json:
            persist: true
        - reports/figures/train_cond_generator_${key}
        - metrics/train_cond_generator_${key}.json:
            cache: false
        - metrics/train_cond_generator_${key}_history.csv:  # plotted by the top-level plots (train against validation loss)
            cache: false

  train_flowbot3d:
    foreach: ${tasks}
    do:
      cmd: >-
        python -m stages.train_generator --model flowbot3d --task ${key}
        --data data/datasets/generator/${key} --assets ${item.assets}
        --ckpt models/flowbot3d/${key}/checkpoint.pt --history metrics/train_flowbot3d_${key}_history.csv
        --metrics metrics/train_flowbot3d_${key}.json --figures reports/figures/train_flowbot3d_${key}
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
        - have/models/flow_metrics.py
        - have/train/generator_eval.py
        - have/data/datasets.py
        - have/sim
        - have/envs.py
        - have/uneven/env.py
        - have/models/batch.py
        - have/data/schema.py
        - have/data/shards.py
        - have/executor.py
        - have/io.py
        - have/models/cond_generator.py
        - have/models/action_field.py
        - have/models/registry.py
        - data/datasets/generator/${key}
        - ${item.assets}
      params:
        - flowbot3d
        - ${item.env}
      outs:
        - models/flowbot3d/${key}/checkpoint.pt:
            persist: true
        - models/flowbot3d/${key}/checkpoint.json:
            persist: true
        - reports/figures/train_flowbot3d_${key}
        - metrics/train_flowbot3d_${key}.json:
            cache: false
        - metrics/train_flowbot3d_${key}_history.csv:  # plotted by the top-level plots (train against validation loss)
            cache: false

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
      - have/envs.py
      - have/uneven/env.py
      - have/models
      - have/nn
      - have/train/config.py
      - have/models/batch.py
      - have/io.py
      - have/train/loop.py
      - have/models/flow_metrics.py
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
      - metrics/eval_uneven.json
    params:
      - analysis
      - verifier.samples
      - env
      - evaluate.policy
    outs:
      - reports/figures/analysis
      - metrics/analysis.json:
          cache: false

  # Pick-up task (docs/uneven.md): how often each policy's lift lies in the CoM interval that the earlier
  # tilts allow, over the rod-set episodes of evaluate@uneven; the paper's Fig. 4 for one fixed episode.
  analysis_uneven:
    cmd: >-
      python -m stages.analysis_uneven --episodes reports/eval/episodes_uneven.csv --assets data/uneven_assets
      --metrics metrics/analysis_uneven.json --figures reports/figures/analysis_uneven
    deps:
      - stages/analysis_uneven.py
      - have/uneven/analysis.py
      - have/uneven/interval.py
      - have/eval/outputs.py
      - have/sim/index.py
      - have/sim/objects.py
      - have/sim/partnet.py
      - have/sim/urdf.py
      - have/io.py
      - have/executor.py
      - reports/eval/episodes_uneven.csv
      - data/uneven_assets
    params:
      - uneven.analysis
      - uneven.env.tilt_threshold
      - uneven.env.spatula_size
    outs:
      - reports/figures/analysis_uneven
      - metrics/analysis_uneven.json:
          cache: false


  # The headline numbers of the run (have/reporting/summary.py): the only DVC metrics, so that
  # `dvc exp show` lists the claims' numbers side by side; every stage's full file stays an output.
  summary:
    cmd: python -m stages.summary --metrics-dir metrics --out metrics/summary.json
    deps:
      - stages/summary.py
      - have/reporting/summary.py
      - have/io.py
      - metrics/eval_fullset.json
      - metrics/eval_heldout.json
      - metrics/eval_doors.json
      - metrics/eval_uneven.json
      - metrics/train_verifier_fullset.json
      - metrics/train_verifier_heldout.json
      - metrics/train_verifier_doors.json
      - metrics/train_verifier_uneven.json
      - metrics/analysis.json
      - metrics/analysis_uneven.json
      - metrics/hier_eval_square_d2.json
      - metrics/hier_eval_nut_assembly_d0.json
      - metrics/hier_eval_threading_d2.json
    metrics:
      - metrics/summary.json:
          cache: false

  report:
    cmd: >-
      python -m stages.report --reports reports --readme reports/README.md --latex reports/tables.tex
      --eval metrics/eval_fullset.json metrics/eval_heldout.json metrics/eval_doors.json metrics/eval_uneven.json
      --analysis metrics/analysis.json --eval-tables reports/tables/eval --eval-figures reports/figures/eval
      --hier metrics/hier_eval_square_d2.json metrics/hier_eval_nut_assembly_d0.json metrics/hier_eval_threading_d2.json
    deps:
      - stages/report.py
      - have/reporting/report.py
      - have/reporting/eval_report.py
      - have/reporting/hier_report.py
      - have/reporting/summary.py
      - have/eval/outputs.py
      - have/io.py
      - metrics/eval_fullset.json
      - metrics/eval_heldout.json
      - metrics/eval_doors.json
      - metrics/eval_uneven.json
      - metrics/analysis.json
      - metrics/hier_eval_square_d2.json
      - metrics/hier_eval_nut_assembly_d0.json
      - metrics/hier_eval_threading_d2.json
      - reports/figures/eval_fullset
      - reports/figures/eval_heldout
      - reports/figures/eval_doors
      - reports/figures/eval_uneven
      - reports/figures/analysis
      - reports/figures/analysis_uneven
      - reports/figures/theory
      - reports/tables/theory
      - reports/figures/dataset_generator_fullset
      - reports/figures/dataset_generator_heldout
      - reports/figures/dataset_generator_doors
      - reports/figures/dataset_generator_uneven
      - reports/figures/dataset_verifier_fullset
      - reports/figures/dataset_verifier_heldout
      - reports/figures/dataset_verifier_doors
      - reports/figures/dataset_verifier_uneven
      - reports/tables/verifier
      - reports/figures/verifier
      - reports/figures/train_generator_fullset
      - reports/figures/train_generator_heldout
      - reports/figures/train_generator_doors
      - reports/figures/train_generator_uneven
      - reports/figures/train_cond_generator_fullset
      - reports/figures/train_cond_generator_heldout
      - reports/figures/train_cond_generator_doors
      - reports/figures/train_cond_generator_uneven
      - reports/figures/train_flowbot3d_fullset
      - reports/figures/train_flowbot3d_heldout
      - reports/figures/train_flowbot3d_doors
      - reports/figures/train_flowbot3d_uneven
    outs:
      - reports/tables/eval
      - reports/figures/eval
      - reports/README.md
      - reports/tables.tex

# Top-level plots (`dvc plots show`, rendered offline: .dvc/plots/offline.html): training against
# validation loss of every model, then each task's policy comparison and the paper's figures.
plots:
  - generator_loss_fullset:
      title: generator loss (fullset)
      x: epoch
      y_label: loss
      y:
        metrics/train_generator_fullset_history.csv: [train_loss, val_loss]
  - generator_loss_heldout:
      title: generator loss (heldout)
      x: epoch
      y_label: loss
      y:
        metrics/train_generator_heldout_history.csv: [train_loss, val_loss]
  - generator_loss_doors:
      title: generator loss (doors)
      x: epoch
      y_label: loss
      y:
        metrics/train_generator_doors_history.csv: [train_loss, val_loss]
  - generator_loss_uneven:
      title: generator loss (uneven)
      x: epoch
      y_label: loss
      y:
        metrics/train_generator_uneven_history.csv: [train_loss, val_loss]
  - conditional_generator_loss_fullset:
      title: conditional generator loss (fullset)
      x: epoch
      y_label: loss
      y:
        metrics/train_cond_generator_fullset_history.csv: [train_loss, val_loss]
  - conditional_generator_loss_heldout:
      title: conditional generator loss (heldout)
      x: epoch
      y_label: loss
      y:
        metrics/train_cond_generator_heldout_history.csv: [train_loss, val_loss]
  - conditional_generator_loss_doors:
      title: conditional generator loss (doors)
      x: epoch
      y_label: loss
      y:
        metrics/train_cond_generator_doors_history.csv: [train_loss, val_loss]
  - conditional_generator_loss_uneven:
      title: conditional generator loss (uneven)
      x: epoch
      y_label: loss
      y:
        metrics/train_cond_generator_uneven_history.csv: [train_loss, val_loss]
  - flowbot3d_loss_fullset:
      title: FlowBot3D loss (fullset)
      x: epoch
      y_label: loss
      y:
        metrics/train_flowbot3d_fullset_history.csv: [train_loss, val_loss]
  - flowbot3d_loss_heldout:
      title: FlowBot3D loss (heldout)
      x: epoch
      y_label: loss
      y:
        metrics/train_flowbot3d_heldout_history.csv: [train_loss, val_loss]
  - flowbot3d_loss_doors:
      title: FlowBot3D loss (doors)
      x: epoch
      y_label: loss
      y:
        metrics/train_flowbot3d_doors_history.csv: [train_loss, val_loss]
  - flowbot3d_loss_uneven:
      title: FlowBot3D loss (uneven)
      x: epoch
      y_label: loss
      y:
        metrics/train_flowbot3d_uneven_history.csv: [train_loss, val_loss]
  - have_verifier_loss_fullset:
      title: HAVE verifier loss (fullset)
      x: epoch
      y_label: loss
      y:
        metrics/train_verifier_fullset_history/have.csv: [train_loss, val_loss]
  - have_verifier_loss_heldout:
      title: HAVE verifier loss (heldout)
      x: epoch
      y_label: loss
      y:
        metrics/train_verifier_heldout_history/have.csv: [train_loss, val_loss]
  - have_verifier_loss_doors:
      title: HAVE verifier loss (doors)
      x: epoch
      y_label: loss
      y:
        metrics/train_verifier_doors_history/have.csv: [train_loss, val_loss]
  - have_verifier_loss_uneven:
      title: HAVE verifier loss (uneven)
      x: epoch
      y_label: loss
      y:
        metrics/train_verifier_uneven_history/have.csv: [train_loss, val_loss]
  - verifier_variants_validation_loss_fullset:
      title: verifier variants, validation loss (fullset)
      x: epoch
      y_label: loss
      y:
        metrics/train_verifier_fullset_history/have.csv: val_loss
        metrics/train_verifier_fullset_history/no_history_loss.csv: val_loss
        metrics/train_verifier_fullset_history/no_uncond_loss.csv: val_loss
        metrics/train_verifier_fullset_history/sparse_action.csv: val_loss
        metrics/train_verifier_fullset_history/pcd_as_result.csv: val_loss
        metrics/train_verifier_fullset_history/vanilla_transformer.csv: val_loss
        metrics/train_verifier_fullset_history/small.csv: val_loss
        metrics/train_verifier_fullset_history/big.csv: val_loss
  - verifier_variants_validation_loss_heldout:
      title: verifier variants, validation loss (heldout)
      x: epoch
      y_label: loss
      y:
        metrics/train_verifier_heldout_history/have.csv: val_loss
        metrics/train_verifier_heldout_history/no_history_loss.csv: val_loss
        metrics/train_verifier_heldout_history/no_uncond_loss.csv: val_loss
        metrics/train_verifier_heldout_history/sparse_action.csv: val_loss
        metrics/train_verifier_heldout_history/pcd_as_result.csv: val_loss
        metrics/train_verifier_heldout_history/vanilla_transformer.csv: val_loss
        metrics/train_verifier_heldout_history/small.csv: val_loss
        metrics/train_verifier_heldout_history/big.csv: val_loss
  - verifier_variants_validation_loss_doors:
      title: verifier variants, validation loss (doors)
      x: epoch
      y_label: loss
      y:
        metrics/train_verifier_doors_history/have.csv: val_loss
        metrics/train_verifier_doors_history/no_history_loss.csv: val_loss
        metrics/train_verifier_doors_history/no_uncond_loss.csv: val_loss
        metrics/train_verifier_doors_history/sparse_action.csv: val_loss
        metrics/train_verifier_doors_history/pcd_as_result.csv: val_loss
        metrics/train_verifier_doors_history/vanilla_transformer.csv: val_loss
        metrics/train_verifier_doors_history/small.csv: val_loss
        metrics/train_verifier_doors_history/big.csv: val_loss
  - reports/figures/eval/doors.png
  - reports/figures/eval_fullset/failure_rate.png
  - reports/figures/eval_heldout/failure_rate.png
  - reports/figures/eval_uneven/failure_rate.png
  - reports/figures/analysis/n_sweep.png
  - reports/figures/analysis/valid_rate.png
  - reports/figures/verifier/variants.png
