# A worker who keeps asking, for bench/soak.py: after `ready`, the steps are one cycle that the
# bench repeats until its --duration runs out. Each cycle fetches a tool, asks for a part and
# stops the robot on its way (Stop), sends the robot home (initialize, composed) and rests; while
# the arm moves the worker waits aside (the station is within its reach).
# Gestures are the default mapping's (pipeline/data/gestures/default.yaml).
name: soak
subject: A
steps:
  - ready                                   # walk from the bench into the zone (first cycle only)
  # a tool: BRING > TOOLS > wrench
  - DG1
  - rest
  - {do: SG7, when: offer BRING}
  - rest
  - {do: SG2, when: validate BRING}
  - rest
  - {do: SG7, when: offer TOOLS}
  - rest
  - {do: SG2, when: validate TOOLS}
  - rest
  - {do: SG7, when: offer wrench}
  - rest
  - {do: SG2, when: validate wrench}
  - aside                                   # clear of the arm while it moves
  - {do: ready, when: robot arrived}
  # a part, stopped on its way: BRING > PARTS > cover, then Stop while the robot moves
  - DG1
  - rest
  - {do: SG7, when: offer BRING}
  - rest
  - {do: SG2, when: validate BRING}
  - rest
  - {do: SG7, when: offer PARTS}
  - rest
  - {do: SG2, when: validate PARTS}
  - rest
  - {do: SG7, when: offer cover}
  - rest
  - {do: SG2, when: validate cover}
  - aside
  - {do: SG4, when: robot moving, hold_s: 2.0}
  - rest
  - {do: ready, when: state idle}
  # home: initialize (DG3 then SG6), validate
  - DG3+SG6
  - rest
  - {do: SG2, when: validate home}
  - aside
  - {do: ready, when: robot arrived}
