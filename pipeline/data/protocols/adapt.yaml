# A new person in about five minutes (issue 21): their calibration blocks, for their own
# thresholds, then 5 repetitions of each static and dynamic gesture, the shots that hri adapt
# fits the heads to.
name: adapt
seed: 0
sections:
  - calibration: {static_s: 10, motion_s: 10}
  - gestures: {labels: [SG1, SG2, SG3, SG4, SG5, SG6, SG7, SG8, DG1, DG2, DG3, DG4], repetitions: 5, sg_s: 3.0, dg_s: 5.0, rest_s: 1.0}
