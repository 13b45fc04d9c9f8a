"""The work cell on the floor plan (m, cell frame, z up): robot base at the origin.

The worker stands at the station facing the robot, inside the interaction zone (the paper's
1 m, section 4.1), and fetches parts from a bench about 3 m away. The station is within the
arm's reach (its home pose puts the flange 6 cm from it), so while the arm moves the worker
waits aside: beside the robot and outside the zone, where the UWB tag is farther from the
arm's paths to the cell's items than the protective separation distance (S_p(0) = 0.67 m with
the default monitor) with room to spare. From there a Stop still counts (the zone gates every
other command).
"""

from __future__ import annotations

import math

import numpy as np

ZONE_RADIUS_M = 1.0
#: Heading of the cell's x axis in the IMUs' own reference (their fusion filter's "north"),
#: rad. The filters know nothing of the cell, so facing the robot is not a round angle; in
#: particular not ±pi, where reported yaw would flip sign from one repetition to the next.
IMU_NORTH_RAD = math.radians(50.0)
STATION = np.array([0.6, 0.0])
ASIDE = np.array([-0.1, -1.4])
BENCH = np.array([3.0, 0.35])


def facing_robot(xy: np.ndarray) -> float:
    """Heading (rad from +x) of a person at ``xy`` looking at the robot base."""
    return math.atan2(-xy[1], -xy[0])
