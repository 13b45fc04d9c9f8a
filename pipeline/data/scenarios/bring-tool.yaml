# A worker brings himself to the station and asks for the screwdriver (paper section 3, Fig. 5):
# Attention, select BRING, validate, select TOOLS, validate, select the screwdriver, validate;
# the robot brings it while the worker waits aside (the station is within the arm's reach), and the
# worker comes back for it. Gestures are the default mapping's (pipeline/data/gestures/default.yaml).
name: bring-tool
subject: A
steps:
  - ready                                   # walk from the bench into the zone
  - DG1                                     # attention
  - rest
  - {do: SG7, when: offer BRING}            # select while BRING is offered
  - rest
  - {do: SG2, when: validate BRING}         # validate
  - rest
  - {do: SG7, when: offer TOOLS}
  - rest
  - {do: SG2, when: validate TOOLS}
  - rest
  - {do: SG7, when: offer screwdriver}
  - rest
  - {do: SG2, when: validate screwdriver}
  - aside                                   # clear of the arm while it moves
  - {do: ready, when: robot arrived}        # back to the station for the screwdriver
