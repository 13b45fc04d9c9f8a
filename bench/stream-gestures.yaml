# bench/stream.py's short gesture session: every gesture 4 times, 3 s of rest between (the arm down,
# so commands stand apart as they do live), and the 5 composed sequences
# twice, in the live stream (event P/R/F1 and latency; the shifts give false activations).
name: stream-gestures
seed: 1
sections:
  - gestures: {labels: [SG1, SG2, SG3, SG4, SG5, SG6, SG7, SG8, DG1, DG2, DG3, DG4], repetitions: 4, sg_s: 3.0, dg_s: 5.0, rest_s: 3.0}
  - composed: {sequences: [[DG1, SG2], [DG2, SG5], [DG3, SG7], [DG4, SG4], [DG1, SG6]], repetitions: 2, step_s: 12}
