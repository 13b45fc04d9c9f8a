# The assembly cell of the paper's use case (section 4.5): the robot brings parts and tools to
# the worker at the station, or is hand-guided (kinesthetic mode). Poses are taught: a
# Cartesian flange pose (metres in the robot base frame, roll/pitch/yaw in degrees, flange
# pointing down) reached by IK in the simulation, and the joint angles (degrees) the Sunrise
# toolbox moves to on the real robot. The joints were found by the simulated iiwa's IK from
# the Cartesian poses (tests/test_runtime.py checks that both still describe the same pose).
# On the real cell, teach each pose by hand guiding and read it back with getJointsPositions.
name: cell
dwell_s: 4.0        # each option is offered this long
passes: 3           # rounds through a layer before giving up
validation_s: 8.0   # time to validate before "not validated"
rel_vel: 0.1        # robot joint speed, fraction of the maximum (slow: a person is near)
home: home
poses:
  home: {joints_deg: [0, 30, 0, -60, 0, 60, 0]}
  base_plate: {joints_deg: [-30.5, 30.1, -4.3, -91.6, 2.5, 58.3, -35.6], position: [0.45, -0.30, 0.35], rpy_deg: [180, 0, 180]}
  cover: {joints_deg: [-15.4, 32.1, -1.7, -97.2, 1.1, 50.8, -17.6], position: [0.50, -0.15, 0.30], rpy_deg: [180, 0, 180]}
  screwdriver: {joints_deg: [25.4, 23.4, 4.7, -93.7, -2.1, 63.1, 30.7], position: [0.45, 0.25, 0.40], rpy_deg: [180, 0, 180]}
  wrench: {joints_deg: [9.5, 32.3, 1.2, -88.0, -0.7, 59.7, 10.8], position: [0.55, 0.10, 0.35], rpy_deg: [180, 0, 180]}
  hex_key: {joints_deg: [37.9, 33.2, 4.4, -95.4, -3.1, 51.5, 43.5], position: [0.40, 0.35, 0.30], rpy_deg: [180, 0, 180]}
menu:
  BRING:
    PARTS:
      base plate: base_plate
      cover: cover
    TOOLS:
      screwdriver: screwdriver
      wrench: wrench
      hex key: hex_key
  KINESTHETIC: hand-guiding
sequence: [base plate, screwdriver, cover]
