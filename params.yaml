# Every knob of the pipeline. `hri` commands read this file from the workspace (an option on the
# command line wins); `dvc repro` runs the same commands, so both agree. The values are the
# paper's where it names one. Keep this file and pipeline/params.py's DEFAULTS the same.
subjects:
  all: [A, B, C, D, E, F, G]   # the paper's seven (simulated here)
  train: [A, B]                # who trains the classifiers (Table 2: the experts)
  experts: [A, B]              # whose calibration data the shared thresholds come from
record:
  seed: 0                      # simulator seed of every session
segmentation:
  w: 20                        # sliding window, frames (eq. 1; best in the paper)
  k_s: 3.0                     # threshold sensitivity (eq. 3; section 4.3)
  tolerance: 5                 # Table 1: overlaps shorter than this many frames are jitter
  ga:
    population: 100            # section 2
    mutation: 0.075            # section 2
    generations: 40
    seed: 0
dataset:
  segmentation: motion         # motion (as the paper) or oracle (annotated blocks)
  calibration: experts         # whose thresholds segment every session (artifacts/calibration/<name>.json)
  sg: [acc, euler]             # SG vector: 15 accelerations + 15 Euler angles (eq. 10-11)
  dg: arm_vectors              # DG frames: upper-arm and forearm directions (eq. 12)
  eta: 42                      # eta': DG frames after bicubic resampling (eq. 13)
  none: true                   # blocks inside work stretches (shift sessions) as 'none' samples (motion only)
train:
  optimizer: scg               # scaled conjugate gradient (Moller 1993), or adam
  patience: 6                  # early stopping: iterations without a better validation loss
  validation: 0.15             # share of the training samples held out for early stopping
  max_iter: 1000
  seed: 0
  sg:
    hidden: 50                 # SG 30-50-8 (section 4.4); a list for more layers
  dg:
    hidden: 20                 # DG 504-20-4 (section 4.4)
eval:
  baselines: true              # random forest (SG), 1-NN DTW and MiniRocket (DG) in the same run
  seed: 0
export:
  model: mlp                   # which heads go into the bundle: mlp or svm
