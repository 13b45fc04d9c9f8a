# As bring-tool, but the worker shows Stop while the robot is on its way: it stops at once
# and the PRTM returns to the first layer.
name: stop-during-motion
subject: A
steps:
  - ready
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
  - {do: SG7, when: offer hex key}
  - rest
  - {do: SG2, when: validate hex key}
  - aside                                   # clear of the arm while it moves
  - {do: SG4, when: robot moving, hold_s: 2.0}  # stop sign while the robot moves
  - rest
  - {when: state idle, wait: 1.0}
