# The pipeline as DVC stages (`dvc repro`), each an `hri` command; every knob is in params.yaml,
# which the commands read themselves, so `dvc repro` and the commands by hand agree. Run with the
# project's environment on PATH (`make repro` does): PATH=.venv/bin:$PATH dvc repro
# The recordings of subjects.all are listed as files below: keep them in step with params.yaml.
stages:
  record:  # the simulated subjects: one full session (Table 2) and one segmentation session (Table 1) each
    foreach: ${subjects.all}
    do:
      cmd: >-
        hri record --subject ${item} --protocol full --no-speech --out recordings/${item}/full.mcap &&
        hri record --subject ${item} --protocol segmentation --no-speech --out recordings/${item}/segmentation.mcap
      deps:
        - pipeline/sim
        - pipeline/data/protocols
        - pipeline/recording
        - pipeline/recorder.py
      params:
        - record
      outs:
        - recordings/${item}/full.mcap
        - recordings/${item}/segmentation.mcap

  record-shift:  # a shift of ordinary work between four commands each: the 'none' samples, false activations live
    foreach: ${subjects.all}
    do:
      cmd: hri record --subject ${item} --protocol shift --no-speech --out recordings/${item}/shift.mcap
      deps:
        - pipeline/sim
        - pipeline/data/protocols
        - pipeline/recording
        - pipeline/recorder.py
      params:
        - record
      outs:
        - recordings/${item}/shift.mcap

  calibrate:  # the experts' pooled GA thresholds (eq. 1-3), which segment everyone's sessions
    cmd: hri calibrate --subject ${dataset.calibration}
    deps:  # the sessions of subjects.experts
      - recordings/A/segmentation.mcap
      - recordings/B/segmentation.mcap
      - pipeline/segmentation
    params:
      - segmentation
      - subjects.experts
      - dataset.calibration
    outs:
      - artifacts/calibration/experts.json
    plots:
      - artifacts/calibration/experts.convergence.json:
          x: generation
          y: error
          title: GA convergence (calibration error per generation)

  segment:  # static and dynamic blocks of every full session
    cmd: hri segment recordings/A/full.mcap recordings/B/full.mcap recordings/C/full.mcap recordings/D/full.mcap recordings/E/full.mcap recordings/F/full.mcap recordings/G/full.mcap --calibration artifacts/calibration/experts.json
    deps:
      - artifacts/calibration/experts.json
      - recordings/A/full.mcap
      - recordings/B/full.mcap
      - recordings/C/full.mcap
      - recordings/D/full.mcap
      - recordings/E/full.mcap
      - recordings/F/full.mcap
      - recordings/G/full.mcap
    outs:
      - artifacts/segments

  dataset:  # SG and DG feature vectors (eq. 10-15) of the motion-segmented blocks; the shifts' work blocks as 'none'
    # (plain `hri dataset build` takes every subject under recordings/: here subjects.all's, listed below)
    cmd: hri dataset build
    deps:
      - artifacts/calibration/experts.json
      - recordings/A/full.mcap
      - recordings/B/full.mcap
      - recordings/C/full.mcap
      - recordings/D/full.mcap
      - recordings/E/full.mcap
      - recordings/F/full.mcap
      - recordings/G/full.mcap
      - recordings/A/shift.mcap
      - recordings/B/shift.mcap
      - recordings/C/shift.mcap
      - recordings/D/shift.mcap
      - recordings/E/shift.mcap
      - recordings/F/shift.mcap
      - recordings/G/shift.mcap
      - pipeline/features
      - pipeline/datasets.py
    params:
      - dataset
      - subjects.all
    outs:
      - artifacts/datasets

  train:  # the MLPs (SCG, early stopping) and SVMs on subjects.train
    cmd: hri train
    deps:
      - artifacts/datasets
      - pipeline/models
      - pipeline/training.py
    params:
      - train
      - subjects.train
    outs:
      - artifacts/models

  eval:  # Table 2 with the baselines; composed gestures from the segmentation sessions
    cmd: hri eval
    deps:
      - artifacts/datasets
      - pipeline/evaluation
      - pipeline/models
      - recordings/A/segmentation.mcap
      - recordings/B/segmentation.mcap
      - recordings/C/segmentation.mcap
      - recordings/D/segmentation.mcap
      - recordings/E/segmentation.mcap
      - recordings/F/segmentation.mcap
      - recordings/G/segmentation.mcap
    params:
      - train
      - eval
      - subjects.train
    outs:
      - artifacts/reports/eval.md
      - artifacts/reports/eval.json
      - artifacts/reports/confusion
    metrics:
      - artifacts/reports/metrics.json:
          cache: false

  eval-segmentation:  # Table 1 and the window sweep
    cmd: hri eval segmentation
    deps:
      - recordings/A/segmentation.mcap
      - recordings/B/segmentation.mcap
      - recordings/C/segmentation.mcap
      - recordings/D/segmentation.mcap
      - recordings/E/segmentation.mcap
      - recordings/F/segmentation.mcap
      - recordings/G/segmentation.mcap
      - pipeline/segmentation
    params:
      - segmentation
      - subjects.all
      - subjects.experts
    outs:
      - artifacts/reports/segmentation.md
      - artifacts/reports/segmentation.json
      - artifacts/reports/segmentation-sweep.png
    metrics:
      - artifacts/reports/segmentation-metrics.json:
          cache: false
    plots:
      - artifacts/reports/segmentation-sweep.json:
          x: w
          y: error
          title: Segmentation error by window size (Table 1 sweep)

  export:  # the versioned ONNX bundle for the cell PC
    cmd: hri export --version 1.0.0
    deps:
      - artifacts/models
      - artifacts/datasets
      - artifacts/calibration/experts.json
      - pipeline/bundle
      - pipeline/evaluation/bundled.py
    params:
      - export
    outs:
      - artifacts/bundles

  stream:  # the bundle live on every subject's shift: false activations during work, the commands, latency
    cmd: hri eval stream recordings/A/shift.mcap recordings/B/shift.mcap recordings/C/shift.mcap recordings/D/shift.mcap recordings/E/shift.mcap recordings/F/shift.mcap recordings/G/shift.mcap --bundle artifacts/bundles/hri-1.0.0.onnx
    deps:
      - artifacts/bundles
      - recordings/A/shift.mcap
      - recordings/B/shift.mcap
      - recordings/C/shift.mcap
      - recordings/D/shift.mcap
      - recordings/E/shift.mcap
      - recordings/F/shift.mcap
      - recordings/G/shift.mcap
      - pipeline/runtime
      - pipeline/evaluation
    outs:
      - artifacts/reports/stream.md
      - artifacts/reports/stream.json
      - artifacts/reports/stream
    metrics:
      - artifacts/reports/stream-metrics.json:
          cache: false

plots:
  - artifacts/reports/confusion/eval-sg-mlp.json:
      template: confusion
      x: actual
      y: predicted
      title: SG MLP confusion (all tested subjects)
  - artifacts/reports/confusion/eval-dg-mlp.json:
      template: confusion
      x: actual
      y: predicted
      title: DG MLP confusion (all tested subjects)
  - artifacts/reports/confusion/eval-sg-svm.json:
      template: confusion
      x: actual
      y: predicted
      title: SG SVM confusion (all tested subjects)
  - artifacts/reports/confusion/eval-dg-svm.json:
      template: confusion
      x: actual
      y: predicted
      title: DG SVM confusion (all tested subjects)
