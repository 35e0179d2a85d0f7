r"""
Collision checks along a timed trajectory: the first contact, and the smallest clearance.

The trajectory is checked at sample times dense enough that **no point of the robot moves
more than the scene's resolution** :math:`\delta` (default 5 mm) between two checks. On
segment :math:`k` of length :math:`h_k` every point moves at most (see
:mod:`traj_node.collision.robot`)

.. math:: \int_{t_k}^{t_{k+1}} \sum_j r_j \, |\dot q_j| \, dt
          \le h_k \sum_j r_j V_{kj}, \qquad
          V_{kj} \ge \max_{[t_k, t_{k+1}]} |\dot q_j|,

so the segment gets :math:`\lceil h_k \sum_j r_j V_{kj} / \delta \rceil` equal steps.
The lever arm :math:`r_j` of a joint above a prismatic one grows with that joint's travel: the
URDF's, or the range the trajectory really covers where that is wider
(:func:`position_bounds`).
The speed bound :math:`V_{kj}` is rigorous: the largest :math:`|\dot q_j|` on a grid of
:math:`m` points of the piece plus half a grid step times a bound on :math:`|\ddot q_j|`
(the sum of its coefficients' magnitudes times powers of :math:`h_k`).
All samples go through the scene's broad phase at once (numpy); fcl measures only the
pairs whose bounding spheres come within the padding.
"""

from dataclasses import dataclass

import numpy as np

from ..core import CollisionError, InvalidInputError

# Samples checked per batch (memory: T x elements x 16 floats of transforms).
CHUNK = 2048
# Speed-bound grid per polynomial piece (at least this many points, 4 per degree).
MIN_GRID = 8
# A trajectory needing more checks than this is refused (it would take minutes).
MAX_SAMPLES = 2_000_000


@dataclass(frozen=True)
class Clearance:
    """
    The smallest clearance along a trajectory, with its time and contact pair.

    ``value`` (m; <= 0 where it collides), ``time`` (s) and the
    :class:`~traj_node.collision.scene.Contact` pair.
    """

    value: float
    time: float
    contact: object

    def describe(self):
        return (f'min clearance {self.value:.4f} m at t = {self.time:.3f} s between '
                f'{self.contact.nearest()}')


def speed_bounds(trajectory):
    r"""(K, n) upper bounds :math:`V_{kj}` of :math:`|\dot q_j|` on each segment."""
    c = trajectory.coefficients
    segments, n, width = c.shape
    degree = width - 1
    if degree == 0:
        return np.zeros((segments, n))
    h = np.diff(trajectory.breaks)
    velocity = c[..., 1:] * np.arange(1, width)                       # (K, n, d)
    m = max(MIN_GRID, 4 * degree)
    tau = h[:, None] * np.linspace(0.0, 1.0, m)[None, :]               # (K, m)
    powers = tau[..., None] ** np.arange(degree)                       # (K, m, d)
    peak = np.abs(np.einsum('knd,kmd->knm', velocity, powers)).max(axis=2)
    if degree < 2:
        return peak
    acceleration = velocity[..., 1:] * np.arange(1, degree)             # (K, n, d - 1)
    hp = h[:, None] ** np.arange(degree - 1)                            # (K, d - 1)
    bound = np.einsum('knd,kd->kn', np.abs(acceleration), hp)
    return peak + bound * (h / (2.0 * (m - 1)))[:, None]


def position_bounds(trajectory, speeds=None):
    """
    Return (n, 2) bounds of each joint's position over ``trajectory``.

    The extremes on the grid of :func:`speed_bounds` widened by half a grid step times the
    speed bound ``speeds`` (K, n) (computed when not given): no position of a piece lies
    beyond them.
    """
    c = trajectory.coefficients
    segments, n, width = c.shape
    speeds = speed_bounds(trajectory) if speeds is None else speeds
    h = np.diff(trajectory.breaks)
    m = max(MIN_GRID, 4 * (width - 1))
    tau = h[:, None] * np.linspace(0.0, 1.0, m)[None, :]               # (K, m)
    positions = np.einsum('knd,kmd->knm', c, tau[..., None] ** np.arange(width))
    slack = speeds * (h / (2.0 * (m - 1)))[:, None]                    # (K, n)
    lower = (positions.min(axis=2) - slack).min(axis=0)
    upper = (positions.max(axis=2) + slack).max(axis=0)
    return np.stack([lower, upper], axis=1)


def check_times(trajectory, scene, resolution=None, joint_names=None):
    """
    Return the (T,) sample times at which ``trajectory`` is checked.

    (T,) sample times, start and end included, between which no robot point moves more
    than ``resolution`` (default the scene's), m.
    """
    resolution = scene.resolution if resolution is None else float(resolution)
    if not resolution > 0:
        raise InvalidInputError(f'resolution is {resolution}: must be > 0 (m)')
    columns = _columns(trajectory, scene)
    engine = scene.engine
    speeds = speed_bounds(trajectory)
    arms, travel = engine.lever_arms, None
    if engine.has_prismatic:  # the travel the trajectory really has, beyond the URDF's too
        travel = position_bounds(trajectory, speeds)[columns]
        arms = engine.lever_arms_within(travel)
    sweep_rate = speeds[:, columns] @ arms                                   # (K,) m/s
    h = np.diff(trajectory.breaks)
    sweeps = h * sweep_rate                                                  # (K,) m
    steps = np.maximum(1.0, np.ceil(sweeps / resolution))
    total = float(steps.sum()) + 1.0  # a float first: an inf or huge count has no int64
    if not total <= MAX_SAMPLES:
        raise InvalidInputError(_too_many_checks(
            total, resolution, float(sweeps.sum()),
            float((h * (speeds[:, columns] @ scene.robot.lever_arms(0.0, travel))).sum()),
            scene.padding))
    steps = steps.astype(np.int64)
    total = int(total)
    segment = np.repeat(np.arange(len(h)), steps)
    first = np.repeat(np.cumsum(steps) - steps, steps)
    fraction = (np.arange(total - 1) - first) / steps[segment]
    times = trajectory.breaks[segment] + fraction * h[segment]
    return np.append(times, trajectory.breaks[-1])


def _too_many_checks(total, resolution, sweep, unpadded, padding):
    """
    Return why a trajectory needs more than :data:`MAX_SAMPLES` checks, naming the cause.

    ``sweep`` (m) bounds how far the robot's points travel along it, ``unpadded`` the same
    without the padding. Where the padding makes most of the sweep (it lengthens every lever
    arm), the padding is what is too large, not the resolution too fine.
    """
    head = (f'the trajectory needs {total:.4g} collision checks at resolution {resolution:g} m '
            f'(more than {MAX_SAMPLES}): its robot points travel up to {sweep:.4g} m')
    if sweep - unpadded > unpadded:
        return (f'{head}, {unpadded:.4g} m without the padding: padding {padding:g} m is too '
                'large (it lengthens the lever arm of every joint by as much)')
    return f'{head}: use a coarser resolution, or split the motion'


def _columns(trajectory, scene):
    names = trajectory.joint_names
    return scene.robot_columns(names, f"a joint of the trajectory ({', '.join(names)})")


def find_collision(trajectory, scene, resolution=None):
    """``(time, Contact)`` of the first collision along ``trajectory``, or None."""
    times = check_times(trajectory, scene, resolution)
    columns = _columns(trajectory, scene)
    engine = scene.engine
    for start in range(0, len(times), CHUNK):
        chunk = times[start:start + CHUNK]
        hit = engine.first_collision(trajectory(chunk)[:, columns])
        if hit is not None:
            return float(chunk[hit[0]]), hit[1]
    return None


def collision_error(time, contact, prefix=''):
    """Return the :class:`CollisionError` of ``contact`` at ``time`` (s, or None)."""
    when = '' if time is None else f'at t = {time:.3f} s '
    return CollisionError(
        f'{prefix}{when}{contact.describe()}', time=time, link=contact.link,
        obstacle=contact.obstacle, other_link=contact.other_link)


def check_collisions(trajectory, scene, resolution=None):
    """
    Raise :class:`CollisionError` at the first collision along ``trajectory``.

    The message names the time, the link and the obstacle (or the other link), e.g.
    ``at t = 0.412 s link 'forearm' collides with obstacle 'table'``. Returns the number of
    configurations checked.
    """
    hit = find_collision(trajectory, scene, resolution)
    if hit is not None:
        raise collision_error(*hit)
    return len(check_times(trajectory, scene, resolution))


def min_clearance(trajectory, scene, resolution=None):
    """
    Return the smallest clearance (:class:`Clearance`) at the check times of ``trajectory``.

    Between two check times no robot point moves more than the resolution, so the true
    minimum is at most ``resolution`` below the value reported (twice that for a pair of
    links).
    """
    times = check_times(trajectory, scene, resolution)
    columns = _columns(trajectory, scene)
    engine = scene.engine
    best = Clearance(np.inf, float(times[0]), None)
    for start in range(0, len(times), CHUNK):
        chunk = times[start:start + CHUNK]
        # Samples whose broad-phase bounds all exceed the best so far cannot beat it.
        values, contacts = engine.clearances(trajectory(chunk)[:, columns], cap=best.value)
        k = int(np.argmin(values))
        if values[k] < best.value:
            best = Clearance(float(values[k]), float(chunk[k]), contacts[k])
    return best
