# A worker who keeps asking, for bench/soak.py: after `ready`, the steps are one cycle that the
# bench repeats until its --duration runs out. Each cycle fetches a tool, asks for a part and
# stops the robot on its way (Stop), sends the robot home (initialize, composed) and rests.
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
  - rest
  - {when: robot arrived, wait: 1.0}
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
  - rest
  - {do: SG4, when: robot moving, hold_s: 2.0}
  - rest
  - {when: state idle, wait: 1.0}
  # home: initialize (DG3 then SG6), validate
  - DG3+SG6
  - rest
  - {do: SG2, when: validate home}
  - rest
  - {when: robot arrived, wait: 3.0}
