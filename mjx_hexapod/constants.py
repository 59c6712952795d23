"""Names and numbering used everywhere (one place, as in playground's *_constants.py).

Legs are numbered as in the paper (Fig. 1): legs 1 and 2 at the front.
Odd legs are on the left (+y), even legs on the right (-y):

    front
    1 --- 2
    3 --- 4
    5 --- 6
    rear

so a tripod gait moves legs 1-4-5 against legs 2-3-6 (Table III's numbering).
A posture is 18 angles, leg-major: leg 1 joints 1-3, leg 2 joints 1-3, ...
Joint 1 swings the leg about the vertical axis (positive = foot forward, on
both sides), joint 2 lifts the femur (0 = horizontal, positive = femur down),
joint 3 bends the knee (0 = tibia in line with the femur, positive = down).
"""

N_LEGS = 6
JOINTS_PER_LEG = 3
N_JOINTS = N_LEGS * JOINTS_PER_LEG

LEG_NAMES = tuple(f"leg{i + 1}" for i in range(N_LEGS))
JOINT_NAMES = tuple(f"leg{i + 1}_j{j + 1}" for i in range(N_LEGS) for j in range(JOINTS_PER_LEG))
FOOT_SITES = tuple(f"foot{i + 1}" for i in range(N_LEGS))
FOOT_GEOMS = tuple(f"foot{i + 1}_geom" for i in range(N_LEGS))
BELLY_GEOMS = tuple(f"belly{j}" for j in range(5))
# Everything that touches the ground: feet and belly spheres (nothing else collides).
COLLIDERS = FOOT_GEOMS + BELLY_GEOMS
# MJX 'window' terrain: proxy box k follows collider k (see terrain.window_blocks).
PROXY_GEOMS = tuple(f"proxy{k}" for k in range(len(COLLIDERS)))
TORSO = "torso"
TRACK_CAMERA = "track"

# +1 for left legs (odd numbers), -1 for right legs.
LEG_SIDE = tuple(1 if i % 2 == 0 else -1 for i in range(N_LEGS))
# Fore-aft position of each mount, in units of robot.leg_spacing.
LEG_ROW = tuple(1 - i // 2 for i in range(N_LEGS))  # front 1, middle 0, rear -1

TRIPOD_GROUPS = ((0, 3, 4), (1, 2, 5))  # legs 1-4-5 and 2-3-6, zero-based
