"""The reaching task, written once for both backends.

Every function here is pure and takes an array namespace ``xp`` (``numpy`` for the classic
MuJoCo environment, ``jax.numpy`` for MJX), so that observation, reward, collision flags,
forward kinematics and target sampling are the same code in both environments.

Units: metres, radians, seconds. Joint order: yaw (about z), shoulder pitch, elbow pitch; a
positive pitch points the link downwards (MuJoCo's right-hand rule about +y).

The reward (per control step of 0.01 s), with d the fingertip-to-target distance in metres,
``a`` the action in [-1, 1]^3, g and c the ground- and self-collision flags (0 or 1), and
R the success radius (5 mm by default):

    r =  - d / 0.1                                    distance: -1 per 10 cm
         + exp(-d / R)                                precision: rises steeply in the last mm
         - 0.05 * |a|^2                               control cost
         - 1.0 * g - 1.0 * c                          collision penalties
         + 0.25 [d < 5 cm] + 0.25 [d < 2 cm]
         + 0.5 [d < 1 cm] + 1.0 [d < R]               staged bonuses
         + 1.0 [reached] [d < R] [no collision]       staying bonus after the first reach
         - 1.0 [reached] [collision]                  collision after the first reach

where [reached] is 1 once the fingertip has been within R at some earlier step of the
episode. The highest reward, at the target and after reaching it, is 4.0 per step. The
staged bonuses are flat inside the radius, so on their own they leave the arm content to
hover just inside it, where any jitter crosses out; the precision term keeps a gradient
towards the centre (it is worth 0.37 at the radius and 0.67 at 0.4 R).
"""

from __future__ import annotations

import math
from types import ModuleType

# --- the arm (must agree with envs/assets/reacher3d.xml) -------------------------------
SHOULDER = (0.0, 0.0, 0.05)  # top of the base, metres
LINK1_LENGTH = 0.1
FINGERTIP_OFFSET = 0.11  # along link 2, Reacher-v4 convention
REACH = LINK1_LENGTH + FINGERTIP_OFFSET  # 0.21 m from the shoulder
LINK_RADIUS = 0.01  # links and fingertip sphere
BASE_RADIUS = 0.02
BASE_TOP = SHOULDER[2]
COLLISION_TOLERANCE = 0.001  # a flag fires when geoms are closer than 1 mm

# --- the task --------------------------------------------------------------------------
CONTROL_DT = 0.01
EPISODE_STEPS = 500
SUCCESS_RADIUS = 0.005
HOLD_STEPS = 50
OBSERVATION_SIZE = 18
ACTION_SIZE = 3

# Target shell around the shoulder: inside the reach with margin, outside the folded arm,
# and at least TARGET_MIN_HEIGHT above the floor.
TARGET_R_MIN = 0.08
TARGET_R_MAX = 0.19
TARGET_MIN_HEIGHT = 0.03
TARGET_MAX_ELEVATION = 1.3  # rad above the horizontal

# Observation scales: the network sees values of order one. Velocities in units of
# 10 rad/s, target position relative to the shoulder in units of the reach, and the
# fingertip-to-target vector in units of 5 cm, so that the 5 mm success radius is 0.1.
VELOCITY_SCALE = 0.1
DELTA_SCALE = 20.0

# Start poses: any yaw, the upper arm raised, the elbow near straight; every such pose is
# free of collisions (tests/envs/test_task.py checks it).
START_SHOULDER = (-1.2, -0.2)
START_ELBOW = (-0.6, 0.6)
# Wide start poses (a training option): the upper arm anywhere from its upper joint limit to a
# little below the horizontal, the elbow bent either way up to 2.2 rad, so that training also
# starts from the bent postures that reaching leaves the arm in (for instance elbow up against
# the shoulder's limit, from which targets above about 56 degrees need another posture).
WIDE_START_SHOULDER = (-1.9, 0.3)
WIDE_START_ELBOW = (-2.2, 2.2)
# Elbow-up start poses (a training option): half the episodes start near the elbow-up pose
# nearest their own target (shoulder within its joint limit), the posture in which the SAN
# meets targets above about 57 degrees and stays short of them; the other half start as the
# task's do.
ELBOW_UP_SHARE = 0.5
ELBOW_UP_JITTER = 0.25  # rad, uniform either way on the shoulder and the elbow
# Trap start poses (a training option): the episodes whose target the elbow-up pose cannot reach
# (its fingertip more than TRAP_SHORT from the target; about 7% of the task's targets, 13% with
# targets uniform in angle) start near that pose, from which the target needs the swing into
# the mirrored posture; all others start as the task's do, so that the elbow-up posture is never
# a start from which the target is simply reached.
TRAP_SHORT = 0.005  # m, the success radius
START_POSES = ("task", "wide", "elbow_up", "trap")
SHOULDER_LIMIT = 1.9  # rad either way, the MJCF's shoulder range (tests/envs/test_elbow_up_starts.py checks both)
ELBOW_LIMIT = 2.8  # rad either way, the MJCF's elbow range


def link_direction(yaw, pitch, xp: ModuleType):
    """Unit vector (..., 3) of a link at the given yaw and pitch (positive pitch: down)."""
    cp = xp.cos(pitch)
    return xp.stack([xp.cos(yaw) * cp, xp.sin(yaw) * cp, -xp.sin(pitch)], axis=-1)


def forward_kinematics(qpos, xp: ModuleType):
    """Returns (elbow, fingertip), each (..., 3) in metres, from joint angles (..., 3)."""
    yaw, shoulder, elbow = qpos[..., 0], qpos[..., 1], qpos[..., 2]
    base = xp.asarray(SHOULDER, dtype=qpos.dtype)
    elbow_pos = base + LINK1_LENGTH * link_direction(yaw, shoulder, xp)
    tip_pos = elbow_pos + FINGERTIP_OFFSET * link_direction(yaw, shoulder + elbow, xp)
    return elbow_pos, tip_pos


def _point_segment_distance(a, b, p, xp: ModuleType):
    """Distance (...) from points p (..., 3) to the segments a-b (..., 3)."""
    ab = b - a
    s = xp.clip(xp.sum((p - a) * ab, axis=-1) / xp.maximum(xp.sum(ab * ab, axis=-1), 1e-12), 0.0, 1.0)
    return xp.sqrt(xp.sum((a + s[..., None] * ab - p) ** 2, axis=-1))


def link2_base_distance(elbow_pos, tip_pos, xp: ModuleType):
    """Smallest distance (...) between the axis of link 2 (elbow to fingertip) and the base's axis.

    The base axis is the segment from the origin to (0, 0, BASE_TOP). The closest pair either
    involves an end of the base axis (a point-to-segment distance), or lies where link 2 is
    between the two heights, where the distance is the horizontal one: a quadratic in the
    segment parameter, minimised in closed form over that interval. Branch-free, so it runs
    under jit as well as in numpy.
    """
    bottom = xp.zeros_like(elbow_pos)
    top = bottom + xp.asarray([0.0, 0.0, BASE_TOP], dtype=elbow_pos.dtype)
    to_ends = xp.minimum(
        _point_segment_distance(elbow_pos, tip_pos, bottom, xp), _point_segment_distance(elbow_pos, tip_pos, top, xp)
    )
    # Interval of the segment parameter s in [0, 1] where 0 <= z(s) <= BASE_TOP.
    z0, dz = elbow_pos[..., 2], tip_pos[..., 2] - elbow_pos[..., 2]
    safe_dz = xp.where(xp.abs(dz) < 1e-12, 1e-12, dz)
    s_a, s_b = (0.0 - z0) / safe_dz, (BASE_TOP - z0) / safe_dz
    flat = xp.abs(dz) < 1e-12
    s_min, s_max = xp.minimum(s_a, s_b), xp.maximum(s_a, s_b)
    lo = xp.where(flat, 0.0, xp.clip(s_min, 0.0, 1.0))
    hi = xp.where(flat, 1.0, xp.clip(s_max, 0.0, 1.0))
    inside = xp.where(flat, (z0 >= 0.0) & (z0 <= BASE_TOP), (s_max >= 0.0) & (s_min <= 1.0))
    # Horizontal distance |c + s d| in the xy plane, minimised over [lo, hi].
    c, d = elbow_pos[..., :2], tip_pos[..., :2] - elbow_pos[..., :2]
    s_star = -xp.sum(c * d, axis=-1) / xp.maximum(xp.sum(d * d, axis=-1), 1e-12)
    s_star = xp.clip(s_star, lo, xp.maximum(lo, hi))
    horizontal = xp.sqrt(xp.sum((c + s_star[..., None] * d) ** 2, axis=-1))
    return xp.where(inside, xp.minimum(horizontal, to_ends), to_ends)


def collision_flags(qpos, xp: ModuleType):
    """Returns (ground, self_collision) as 0/1 floats (...) for joint angles (..., 3).

    Ground: a link or the fingertip within COLLISION_TOLERANCE of the floor. Link 1 starts at
    the shoulder (0.05 m up), so its lowest point is the elbow; link 2's is the elbow or the tip.
    Self: link 2 or the fingertip against the base column, the only non-adjacent pair that the
    joint limits leave possible (the fingertip cannot fold back onto link 1 within +-2.8 rad).
    """
    return collision_flags_at(*forward_kinematics(qpos, xp), xp)


def collision_flags_at(elbow_pos, tip_pos, xp: ModuleType):
    """``collision_flags`` from the elbow and fingertip positions (..., 3) that
    ``forward_kinematics`` returned, for a caller that already has them."""
    lowest = xp.minimum(elbow_pos[..., 2], tip_pos[..., 2])
    ground = lowest < LINK_RADIUS + COLLISION_TOLERANCE
    gap = link2_base_distance(elbow_pos, tip_pos, xp)
    self_collision = gap < BASE_RADIUS + LINK_RADIUS + COLLISION_TOLERANCE
    return ground.astype(elbow_pos.dtype), self_collision.astype(elbow_pos.dtype)


TARGET_ELEVATIONS = ("volume", "angle", "top")
TOP_ELEVATION = math.radians(50.0)  # "top": the lower edge of the band that half its targets are drawn in


def target_from_uniform(u, xp: ModuleType, elevation: str = "volume"):
    """Maps uniform samples u (..., 3) in [0, 1) to targets (..., 3) in metres.

    Spherical coordinates about the shoulder: the radius uniform in volume over
    [TARGET_R_MIN, TARGET_R_MAX], the azimuth uniform over the circle, and the elevation
    between the lowest one that keeps the target TARGET_MIN_HEIGHT above the floor and
    TARGET_MAX_ELEVATION. ``elevation="volume"`` (the task's distribution, used by every
    evaluation) draws its sine uniformly, so that targets are uniform in the shell's volume
    and their density falls as cos(elevation) towards the top; ``"angle"`` draws the angle
    itself uniformly, which gives the highest targets about twice the share (a training
    option for a policy that must also hold near the top of the shell); ``"top"`` draws half
    its targets as ``"angle"`` does and the other half uniformly in angle from TOP_ELEVATION to
    the top (u[..., 1] below or above 0.5), which about doubles again the share of targets that
    the elbow-up posture cannot reach (with ``start_poses="trap"``, the share of trap starts).
    """
    if elevation not in TARGET_ELEVATIONS:
        raise ValueError(f"elevation must be one of {', '.join(TARGET_ELEVATIONS)}, got {elevation!r}")
    r3 = TARGET_R_MIN**3 + u[..., 0] * (TARGET_R_MAX**3 - TARGET_R_MIN**3)
    r = r3 ** (1.0 / 3.0)
    sin_low = xp.maximum((TARGET_MIN_HEIGHT - SHOULDER[2]) / r, -1.0)
    if elevation == "volume":
        sin_el = sin_low + u[..., 1] * (math.sin(TARGET_MAX_ELEVATION) - sin_low)
    else:  # uniform in angle from ``low`` to the top
        low, v = xp.arcsin(sin_low), u[..., 1]
        if elevation == "top":  # the lower half of the sample as "angle", the upper half in the top band
            lower = v < 0.5
            low, v = xp.where(lower, low, TOP_ELEVATION), xp.where(lower, 2.0 * v, 2.0 * v - 1.0)
        sin_el = xp.sin(low + v * (TARGET_MAX_ELEVATION - low))
    cos_el = xp.sqrt(xp.maximum(1.0 - sin_el**2, 0.0))
    az = (2.0 * u[..., 2] - 1.0) * math.pi
    offset = xp.stack([r * cos_el * xp.cos(az), r * cos_el * xp.sin(az), r * sin_el], axis=-1)
    return offset + xp.asarray(SHOULDER, dtype=u.dtype)


def start_qpos_from_uniform(u, xp: ModuleType):
    """Maps uniform samples u (..., 3) in [0, 1) to a collision-free start pose (..., 3)."""
    yaw = (2.0 * u[..., 0] - 1.0) * math.pi
    shoulder = START_SHOULDER[0] + u[..., 1] * (START_SHOULDER[1] - START_SHOULDER[0])
    elbow = START_ELBOW[0] + u[..., 2] * (START_ELBOW[1] - START_ELBOW[0])
    return xp.stack([yaw, shoulder, elbow], axis=-1)


def wide_start_qpos_from_uniform(u, fallback, xp: ModuleType):
    """Maps uniform samples u (..., 3) in [0, 1) to a pose (..., 3) over the wide start ranges;
    where that pose has a collision flag, ``fallback`` (..., 3), a pose of the task's starts."""
    yaw = (2.0 * u[..., 0] - 1.0) * math.pi
    shoulder = WIDE_START_SHOULDER[0] + u[..., 1] * (WIDE_START_SHOULDER[1] - WIDE_START_SHOULDER[0])
    elbow = WIDE_START_ELBOW[0] + u[..., 2] * (WIDE_START_ELBOW[1] - WIDE_START_ELBOW[0])
    wide = xp.stack([yaw, shoulder, elbow], axis=-1)
    return xp.where(_collision_free(wide, xp)[..., None], wide, fallback)


def _collision_free(qpos, xp: ModuleType):
    """True (...) where the pose (..., 3) raises neither collision flag."""
    ground, self_collision = collision_flags(qpos, xp)
    return xp.maximum(ground, self_collision) == 0


def elbow_up_qpos(target, xp: ModuleType):
    """The pose (..., 3) nearest ``target`` (..., 3) with the elbow bent up (elbow >= 0).

    The arm's plane goes through the target (yaw towards it). Where the exact solution needs
    the shoulder beyond SHOULDER_LIMIT (high targets), the shoulder stays at the limit and the
    elbow points link 2 at the target, which leaves the fingertip short of it.
    """
    rel = target - xp.asarray(SHOULDER, dtype=target.dtype)
    yaw = xp.arctan2(rel[..., 1], rel[..., 0])
    h = xp.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    v = rel[..., 2]
    d2 = h**2 + v**2
    cos_e = (d2 - LINK1_LENGTH**2 - FINGERTIP_OFFSET**2) / (2.0 * LINK1_LENGTH * FINGERTIP_OFFSET)
    elbow = xp.arccos(xp.minimum(xp.maximum(cos_e, -1.0), 1.0))
    pitch = xp.arctan2(-v, h)  # pitch of the shoulder-to-target line (positive: down)
    shoulder = pitch - xp.arctan2(FINGERTIP_OFFSET * xp.sin(elbow), LINK1_LENGTH + FINGERTIP_OFFSET * xp.cos(elbow))
    limited = xp.maximum(shoulder, -SHOULDER_LIMIT)
    # at the limit: the elbow that points link 2 from the elbow joint at the target
    eh, ev = LINK1_LENGTH * xp.cos(limited), -LINK1_LENGTH * xp.sin(limited)
    pointed = xp.arctan2(-(v - ev), h - eh) - limited
    pointed = xp.minimum(xp.maximum(pointed, 0.0), ELBOW_LIMIT)
    elbow = xp.where(shoulder < -SHOULDER_LIMIT, pointed, elbow)
    return xp.stack([yaw, limited, elbow], axis=-1)


def elbow_up_start_qpos_from_uniform(u, target, fallback, xp: ModuleType):
    """With probability ELBOW_UP_SHARE (u[..., 0] below it), the elbow-up pose nearest
    ``target`` jittered by up to ELBOW_UP_JITTER (u[..., 1:3]) within the joint limits; else,
    or where that pose has a collision flag, ``fallback`` (..., 3), a pose of the task's starts."""
    up = _jittered(elbow_up_qpos(target, xp), u, xp)
    use = ((u[..., 0] < ELBOW_UP_SHARE) & _collision_free(up, xp))[..., None]
    return xp.where(use, up, fallback)


def _jittered(pose, u, xp: ModuleType):
    """An elbow-up ``pose`` (..., 3) with its shoulder and elbow moved by up to ELBOW_UP_JITTER
    (uniform samples u[..., 1:3]), within the joint limits and the elbow kept up."""
    jitter = (2.0 * u[..., 1:3] - 1.0) * ELBOW_UP_JITTER
    shoulder = xp.minimum(xp.maximum(pose[..., 1] + jitter[..., 0], -SHOULDER_LIMIT), SHOULDER_LIMIT)
    elbow = xp.minimum(xp.maximum(pose[..., 2] + jitter[..., 1], 0.0), ELBOW_LIMIT)
    return xp.stack([pose[..., 0], shoulder, elbow], axis=-1)


def trap_start_qpos_from_uniform(u, target, fallback, xp: ModuleType):
    """Where the elbow-up pose nearest ``target`` leaves the fingertip more than TRAP_SHORT short
    of it, that pose jittered by up to ELBOW_UP_JITTER (u[..., 1:3]) within the joint limits;
    else, or where that pose has a collision flag, ``fallback`` (..., 3), a pose of the task's starts."""
    pose = elbow_up_qpos(target, xp)
    short = xp.sqrt(xp.sum((forward_kinematics(pose, xp)[1] - target) ** 2, axis=-1)) > TRAP_SHORT
    up = _jittered(pose, u, xp)
    return xp.where((short & _collision_free(up, xp))[..., None], up, fallback)


def training_start_qpos(start_poses: str, u, target, task_pose, xp: ModuleType):
    """The start pose (..., 3) of ``start_poses`` ("task", "wide", "elbow_up" or "trap",
    START_POSES) from uniform samples u (..., 3), the episode's ``target`` and its pose of the
    task's starts."""
    if start_poses == "wide":
        return wide_start_qpos_from_uniform(u, task_pose, xp)
    if start_poses == "elbow_up":
        return elbow_up_start_qpos_from_uniform(u, target, task_pose, xp)
    if start_poses == "trap":
        return trap_start_qpos_from_uniform(u, target, task_pose, xp)
    return task_pose


def observation(qpos, qvel, target, fingertip, ground, self_collision, reached, xp: ModuleType):
    """The 18 observed values (..., 18), float, scaled as the constants above say.

    cos q (3), sin q (3), joint velocities (3), target relative to the shoulder (3), the
    fingertip-to-target vector (3), ground-collision flag, self-collision flag, reached flag
    (fingertip within the success radius now).
    """
    shoulder = xp.asarray(SHOULDER, dtype=qpos.dtype)
    return xp.concatenate(
        [
            xp.cos(qpos),
            xp.sin(qpos),
            VELOCITY_SCALE * qvel,
            (target - shoulder) / REACH,
            DELTA_SCALE * (target - fingertip),
            ground[..., None],
            self_collision[..., None],
            reached[..., None],
        ],
        axis=-1,
    )


def reward(distance, action, ground, self_collision, reached_before, success_radius, xp: ModuleType):
    """The per-step reward of the module docstring (...): floats, distance in metres."""
    dtype = distance.dtype
    within = (distance < success_radius).astype(dtype)
    collided = xp.maximum(ground, self_collision)
    staged = (
        0.25 * (distance < 0.05).astype(dtype)
        + 0.25 * (distance < 0.02).astype(dtype)
        + 0.5 * (distance < 0.01).astype(dtype)
        + 1.0 * within
    )
    after_reach = reached_before * (within * (1.0 - collided) - collided)
    return (
        -distance / 0.1
        + xp.exp(-distance / success_radius)
        - 0.05 * xp.sum(action**2, axis=-1)
        - ground
        - self_collision
        + staged
        + after_reach
    )
