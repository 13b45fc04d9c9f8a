# bench/adapt.py's test session of a new person: every gesture 10 times with 3 s of rest between
# (the arm down, so the live recognizer's events stand apart), recorded after their adapt session.
name: adapt-test
seed: 1
sections:
  - gestures: {labels: [SG1, SG2, SG3, SG4, SG5, SG6, SG7, SG8, DG1, DG2, DG3, DG4], repetitions: 10, sg_s: 3.0, dg_s: 5.0, rest_s: 3.0}
