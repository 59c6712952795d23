"""Walking knowledge of a gait (paper III.B, Fig. 12-13, Table III), as pure functions.

The knowledge the paper transfers is "the trajectory pattern of each leg and
the phase between legs". From a chromosome:

* ``foot_paths``: each foot's path over one cycle in the body frame, by
  forward kinematics of the commanded joint angles (Fig. 12), sampled at
  ``transfer.path_samples`` phases of the cycle, ``[M, 6, 3]``.
* the first Fourier harmonic of each path, ``c_m = (2/M) sum_j p_mj e^{-2 pi i j/M}``
  (complex ``[6, 3]``): the path's dominant cyclic motion, holding both
  its shape and its timing.
* ``motion_vectors`` (Fig. 13): the major axis of each leg's first-harmonic
  ellipse, ``[6, 3]``: the direction and size of its stroke.
* ``leg_phases``: the cycle phase in ``[0, 1)`` at which each foot is highest
  (argument of the vertical harmonic), and ``phase_groups``: legs whose
  phases lie within ``transfer.phase_tolerance_deg`` share a group, numbered
  in leg order (Table III). For a tripod gait, legs 1-4-5 against 2-3-6.

* ``vertices``: the foot positions the gait's postures command, ``[P, 6, 3]``
  (padded rows repeat the first posture): the corners of each foot path.

``gait_features`` packs one gait into a fixed vector of
``F = 1 + 3 * 18 + P * 18`` numbers (163 for P = 6):
``[n, mean[6,3], Re c[6,3], Im c[6,3], vertices[P,6,3]]`` (see
:mod:`mjx_hexapod.transfer`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjx_hexapod import constants
from mjx_hexapod.config import DEFAULT, Config
from mjx_hexapod.genome import Chromosome
from mjx_hexapod.kinematics import forward_kinematics

N_HARMONIC = 1 + 3 * constants.N_LEGS * 3


def n_features(config: Config = DEFAULT) -> int:
    """Length of a feature vector: the harmonic part plus the path vertices."""
    return N_HARMONIC + config.mgg.padded_postures * constants.N_LEGS * 3


def cycle_angles(chromosome: Chromosome, samples: int, config: Config = DEFAULT):
    """Commanded joint angles at ``samples`` evenly spaced phases of one cycle, ``[M, 18]``.

    Phase ``k/n`` is posture ``k``; between postures the angles move as
    :func:`genome.joint_targets` moves them (linear, or held).
    """
    n = chromosome.length
    s = jnp.arange(samples) / samples * n
    k = jnp.floor(s).astype(jnp.int32)
    frac = (s - k)[:, None]
    cur = chromosome.postures[k % n]
    nxt = chromosome.postures[(k + 1) % n]
    if config.control.interpolation == "linear":
        return cur + frac * (nxt - cur)
    return cur


def foot_paths(chromosome: Chromosome, config: Config = DEFAULT, samples: int | None = None):
    """Fig. 12: foot paths over one cycle in the body frame, ``[M, 6, 3]`` metres."""
    samples = config.transfer.path_samples if samples is None else samples
    return forward_kinematics(cycle_angles(chromosome, samples, config), config)


def harmonics(paths):
    """Mean ``[6, 3]`` and first harmonic ``c`` (complex ``[6, 3]``) of paths ``[M, 6, 3]``."""
    m = paths.shape[0]
    w = jnp.exp(-2j * jnp.pi * jnp.arange(m) / m)
    mean = jnp.mean(paths, 0)
    # full float32 on every device, as forward_kinematics (a GPU would otherwise use TF32 tensor cores)
    c = (2.0 / m) * jnp.tensordot(w, paths.astype(jnp.complex64), axes=(0, 0), precision=jax.lax.Precision.HIGHEST)
    return mean, c


def motion_vectors(c):
    """Fig. 13: major axis of each leg's harmonic ellipse ``Re(c e^{-i a})``, ``[6, 3]``.

    The axis is signed to point backwards (the stance stroke that pushes the
    body forward has a foot moving to -x).
    """
    re, im = jnp.real(c), jnp.imag(c)
    # maximise |re cos a + im sin a|^2 over a
    a = 0.5 * jnp.arctan2(2 * jnp.sum(re * im, -1), jnp.sum(re * re - im * im, -1))
    v = 2 * (re * jnp.cos(a)[..., None] + im * jnp.sin(a)[..., None])
    return jnp.where(v[..., :1] > 0, -v, v)


def leg_phases(c):
    """Cycle phase in ``[0, 1)`` at which each foot is highest, ``[6]``."""
    # z(phi) ~ Re(c_z e^{2 pi i phi}) is largest at phi = -arg(c_z) / 2 pi
    return jnp.mod(-jnp.angle(c[..., 2]) / (2 * jnp.pi), 1.0)


def phase_groups(phases, tolerance_deg: float = 45.0) -> np.ndarray:
    """Table III: group number (1, 2, ...) of every leg; legs within the tolerance share one.

    Greedy in leg order: a leg joins the first group whose first leg's phase
    is within ``tolerance_deg`` (circularly), else opens a new group.
    """
    phases = np.asarray(phases)
    tol = tolerance_deg / 360.0
    refs, groups = [], np.zeros(len(phases), int)
    for leg, p in enumerate(phases):
        for g, ref in enumerate(refs):
            dist = abs((p - ref + 0.5) % 1.0 - 0.5)
            if dist <= tol:
                groups[leg] = g + 1
                break
        else:
            refs.append(p)
            groups[leg] = len(refs)
    return groups


def vertices(chromosome: Chromosome, config: Config = DEFAULT):
    """Foot positions (body frame) commanded by each posture of the cycle, ``[P, 6, 3]``.

    Rows past the cycle's length repeat posture 0 (they are never read).
    """
    p = chromosome.postures
    rows = jnp.arange(p.shape[0])
    p = jnp.where((rows < chromosome.length)[:, None], p, p[0])
    return forward_kinematics(p, config)


def gait_features(chromosome: Chromosome, config: Config = DEFAULT):
    """One gait's knowledge as a fixed vector ``[F]``: ``[n, mean, Re c, Im c, vertices]``."""
    mean, c = harmonics(foot_paths(chromosome, config))
    return jnp.concatenate([
        jnp.asarray(chromosome.length, jnp.float32)[None],
        mean.reshape(-1),
        jnp.real(c).reshape(-1),
        jnp.imag(c).reshape(-1),
        vertices(chromosome, config).reshape(-1),
    ]).astype(jnp.float32)


def unpack(features):
    """``(n, mean[6,3], c[6,3] complex, vertices[P,6,3])`` from a feature vector ``[..., F]``."""
    n = jnp.round(features[..., 0]).astype(jnp.int32)
    k = constants.N_LEGS * 3
    shape = features.shape[:-1] + (constants.N_LEGS, 3)
    mean = features[..., 1:1 + k].reshape(shape)
    c = (features[..., 1 + k:1 + 2 * k] + 1j * features[..., 1 + 2 * k:1 + 3 * k]).reshape(shape)
    verts = features[..., N_HARMONIC:].reshape(features.shape[:-1] + (-1, constants.N_LEGS, 3))
    return n, mean, c, verts


def batch_features(chromosomes: Chromosome, config: Config = DEFAULT):
    """:func:`gait_features` over any batch shape, ``[..., F]``."""
    flat = chromosomes.reshape(-1)
    out = jax.vmap(lambda c: gait_features(c, config))(flat)
    return out.reshape(chromosomes.batch_shape + (n_features(config),))
