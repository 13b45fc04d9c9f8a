# The EAAI inertial-gestures recordings (../shared/datasets/eaai-inertial-gestures/):
# a wrist and a finger unit, each an MMA7260Q accelerometer (±1.5 g range) and an
# IXZ-500 gyroscope (±110 °/s, x and z axes only), raw ADC counts, 16 ms steps.
#
# Count-to-SI assumptions (the readme names the datasheets, not the board):
# - A 10-bit ADC with a 5.0 V reference: 1023 / 5 = 204.6 counts per volt. This is what
#   the data says: the gyros' zero-rate output of 1.35 V reads 276 counts (medians
#   277-281 here), and the accelerometers clip at 663 counts, just under a 3.3 V supply
#   (675 counts).
# - MMA7260Q at 1.5 g, 3.3 V supply: 0 g at Vdd / 2 = 1.65 V (337.6 counts) and
#   800 mV/g (163.7 counts/g), so 1 count = 9.80665 / 163.68 = 0.05991 m/s² and the
#   offset is -337.6 counts = -20.226 m/s². The datasheet allows ±10 % on both per
#   part: at rest the finger unit reads 0.95 g, the wrist unit 1.26 g (medians).
#   The motion feature removes gravity by a low-pass (no orientation here), so
#   segmentation does not depend on the offset.
# - IXZ-500 X4.5OUT/Z4.5OUT: 9.1 mV/(°/s) (1.862 counts per °/s) around 1.35 V, so
#   1 count = 0.009374 rad/s and the offset is -276.2 counts = -2.5892 rad/s.
# - TimeStamp is in milliseconds from the start of the measurement.
name: eaai
rate_hz: 62.5
table:
  columns: [wrist.acc.x, wrist.acc.y, wrist.acc.z, wrist.gyr.x, wrist.gyr.z,
            finger.acc.x, finger.acc.y, finger.acc.z, finger.gyr.x, finger.gyr.z, time]
  time_scale: 0.001
sites:
  wrist:
    acc: {axes: xyz, scale: 0.0599136, offset: -20.2262}
    gyr: {axes: xz, scale: 0.00937412, offset: -2.58922}
  finger:
    acc: {axes: xyz, scale: 0.0599136, offset: -20.2262}
    gyr: {axes: xz, scale: 0.00937412, offset: -2.58922}
