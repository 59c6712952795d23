"""Hand-built reference gaits."""

from __future__ import annotations

import numpy as np

from mjx_hexapod import constants
from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.genome import Chromosome, make_chromosome


def tripod_postures(swing_deg: float = 20.0, lift_deg: float = 15.0, config: Config = DEFAULT) -> np.ndarray:
    """The 4 postures of a tripod gait, ``[4, 18]`` radians.

    Legs 1-4-5 (group A) and 2-3-6 (group B) alternate: A lifts and swings
    forward while B, on the ground, swings back and pushes the body forward;
    A lands; then the roles swap. "Down" is the Table I initial posture
    (joint 2 = joint 3 = 45 deg), "lifted" sets joint 2 to ``lift_deg``.
    """
    down = config.robot.initial_deg[1]
    knee = config.robot.initial_deg[2]

    def posture(a_swing, a_lift, b_swing, b_lift):
        p = np.zeros((constants.N_LEGS, 3))
        for leg in range(constants.N_LEGS):
            in_a = leg in constants.TRIPOD_GROUPS[0]
            swing, lifted = (a_swing, a_lift) if in_a else (b_swing, b_lift)
            p[leg] = (swing, lift_deg if lifted else down, knee)
        return np.deg2rad(p).reshape(-1)

    s = swing_deg
    return np.stack([
        posture(+s, True, -s, False),   # A swings forward in the air, B pushes back
        posture(+s, False, -s, False),  # A lands
        posture(-s, False, +s, True),   # A pushes back, B swings forward in the air
        posture(-s, False, +s, False),  # B lands
    ])


def tripod_gait(config: Config = DEFAULT, **kwargs) -> Chromosome:
    """The reference tripod gait as a :class:`Chromosome` (4 postures)."""
    return make_chromosome(tripod_postures(config=config, **kwargs), config)
