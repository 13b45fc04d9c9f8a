# A few minutes of a shift at the cell: ordinary assembly work (no gesture meant) with a
# sparse command now and then, for false activations per hour of work and recall on streams.
# Each command is prompted after 2 s standing ready at the station.
name: shift
seed: 0
sections:
  - work: {seconds: 80, activities: [bins, screw, talk, bins]}
  - gestures: {labels: [DG1], repetitions: 1, dg_s: 5.0, rest_s: 1.0, ready_s: 2.0}
  - work: {seconds: 80, activities: [carry, screw, scratch, bins]}
  - gestures: {labels: [SG7], repetitions: 1, sg_s: 3.0, rest_s: 1.0, ready_s: 2.0}
  - work: {seconds: 80, activities: [walk, bins, talk, screw]}
  - gestures: {labels: [SG2], repetitions: 1, sg_s: 3.0, rest_s: 1.0, ready_s: 2.0}
  - work: {seconds: 80, activities: [screw, scratch, carry, bins]}
  - gestures: {labels: [SG4], repetitions: 1, sg_s: 3.0, rest_s: 1.0, ready_s: 2.0}
  - work: {seconds: 40, activities: [talk, bins]}
