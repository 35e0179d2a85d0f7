r"""
Linear segments with parabolic blends through via points (Craig §7.3; Mittal & Nagrath §7.2.3).

Between waypoints the joint moves at constant velocity; near each waypoint a parabola of
constant acceleration :math:`\ddot\theta_k` blends one velocity into the next. With waypoint
times :math:`t_k`, durations :math:`t_{d,jk} = t_k - t_j` and blend accelerations of given
magnitude (Craig eqs. 7.24-7.31):

interior segments and points

.. math:: \dot\theta_{jk} = \frac{\theta_k - \theta_j}{t_{d,jk}}, \qquad
          \ddot\theta_k = \operatorname{sgn}(\dot\theta_{kl} - \dot\theta_{jk})
          |\ddot\theta_k|, \qquad
          t_k = \frac{\dot\theta_{kl} - \dot\theta_{jk}}{\ddot\theta_k}, \qquad
          t_{jk} = t_{d,jk} - \tfrac12 t_j - \tfrac12 t_k

first segment (the whole start blend lies inside it; start at rest)

.. math:: \ddot\theta_1 = \operatorname{sgn}(\theta_2 - \theta_1)|\ddot\theta_1|, \quad
          t_1 = t_{d,12} - \sqrt{t_{d,12}^2 - \frac{2(\theta_2 - \theta_1)}{\ddot\theta_1}},
          \quad \dot\theta_{12} = \frac{\theta_2 - \theta_1}{t_{d,12} - \tfrac12 t_1},
          \quad t_{12} = t_{d,12} - t_1 - \tfrac12 t_2

last segment (ends at rest)

.. math:: \ddot\theta_n = \operatorname{sgn}(\theta_{n-1} - \theta_n)|\ddot\theta_n|, \quad
          t_n = t_{d} - \sqrt{t_{d}^2 + \frac{2(\theta_n - \theta_{n-1})}{\ddot\theta_n}},
          \quad \dot\theta_{n-1,n} = \frac{\theta_n - \theta_{n-1}}{t_d - \tfrac12 t_n},
          \quad t_{n-1,n} = t_d - t_n - \tfrac12 t_{n-1}

Interior blends are centred on their waypoint time, so the path passes *near* each via point
(the straight lines go through it, the blend cuts the corner) and exactly through start and
goal; velocity is continuous everywhere. With two waypoints this is the symmetric LSPB of
Spong/Mittal eq. 7.21. Blends that would overlap (a negative linear duration) are rejected.
"""

from dataclasses import dataclass

import numpy as np

from .errors import InfeasibleError, InvalidInputError
from .methods.lspb_via import LspbViaOptions
from .piecewise_acceleration import trajectory_from_accelerations
from .validation import finite_array

# Bisection steps for the minimum acceleration scale that removes a blend overlap.
SCALE_BISECTIONS = 60


@dataclass(frozen=True)
class ViaBlendProfile:
    """
    The LSPB-through-via-points solution; N waypoints, n joints.

    ``blend_times``/``blend_accelerations`` (N, n): duration and signed acceleration of the
    blend at each waypoint. ``linear_velocities``/``linear_durations`` (N - 1, n): velocity and
    duration of the straight part of each segment. ``times`` (N,), ``positions`` (N, n).
    """

    times: np.ndarray
    positions: np.ndarray
    blend_times: np.ndarray
    blend_accelerations: np.ndarray
    linear_velocities: np.ndarray
    linear_durations: np.ndarray


def require_rest(request):
    """Raise InvalidInputError if a waypoint gives a non-zero velocity or acceleration."""
    for i, w in enumerate(request.waypoints):
        for key in ('velocities', 'accelerations'):
            values = getattr(w, key)
            if values is not None and np.any(values != 0):
                j = int(np.argmax(values != 0))
                raise InvalidInputError(
                    f"waypoints[{i}].{key} of joint '{request.joint_names[j]}' is {values[j]}: "
                    f"method '{request.method}' starts and ends at rest and sets via velocities "
                    'itself (give 0 or leave it out)'
                )


def _solve(times, positions, magnitudes):
    """
    Solve Craig's equations for one acceleration table.

    Returns a profile (maybe overlapping) or None where a first/last-segment square root has
    no real solution.
    """
    durations = np.diff(times)[:, None]                       # (N-1, 1)
    deltas = np.diff(positions, axis=0)                       # (N-1, n)
    count = len(times)
    blend_times = np.zeros_like(positions)
    blend_accel = np.zeros_like(positions)
    velocities = deltas / durations

    if count == 2:
        # Symmetric trapezoid (Mittal eq. 7.21), with the start acceleration.
        a = np.sign(deltas[0]) * magnitudes[0]
        radicand = durations[0] ** 2 / 4 - np.abs(deltas[0]) / magnitudes[0]
        if (radicand < -1e-12 * durations[0] ** 2).any():
            return None
        blend = np.abs(deltas[0]) / magnitudes[0] / (durations[0] / 2 + np.sqrt(
            np.maximum(radicand, 0.0)))
        blend_times[:] = blend
        blend_accel[0], blend_accel[1] = a, -a
        velocities[0] = a * blend
        linear = durations - 2 * blend[None, :]
        return ViaBlendProfile(times, positions, blend_times, blend_accel, velocities, linear)

    first_a = np.sign(deltas[0]) * magnitudes[0]
    last_a = np.sign(-deltas[-1]) * magnitudes[-1]
    first_radicand = durations[0] ** 2 - 2 * np.abs(deltas[0]) / magnitudes[0]
    last_radicand = durations[-1] ** 2 - 2 * np.abs(deltas[-1]) / magnitudes[-1]
    if (first_radicand < 0).any() or (last_radicand < 0).any():
        return None
    # t = td - sqrt(td² - 2|Δ|/|a|) written as 2|Δ|/|a| / (td + sqrt(...)): no cancellation.
    blend_times[0] = 2 * np.abs(deltas[0]) / magnitudes[0] / (durations[0] + np.sqrt(
        first_radicand))
    blend_times[-1] = 2 * np.abs(deltas[-1]) / magnitudes[-1] / (durations[-1] + np.sqrt(
        last_radicand))
    blend_accel[0], blend_accel[-1] = first_a, last_a
    velocities[0] = deltas[0] / (durations[0] - blend_times[0] / 2)
    velocities[-1] = deltas[-1] / (durations[-1] - blend_times[-1] / 2)

    change = np.diff(velocities, axis=0)                      # (N-2, n) at interior points
    blend_accel[1:-1] = np.sign(change) * magnitudes[1:-1]
    blend_times[1:-1] = np.abs(change) / magnitudes[1:-1]

    linear = durations - blend_times[:-1] / 2 - blend_times[1:] / 2
    linear[0] -= blend_times[0] / 2                           # the start blend lies inside
    linear[-1] -= blend_times[-1] / 2                         # and so does the final one
    return ViaBlendProfile(times, positions, blend_times, blend_accel, velocities, linear)


def _feasible(profile, tolerance):
    return profile is not None and (profile.linear_durations >= -tolerance).all()


def via_blend_profile(times, positions, accelerations, joint_names, *,
                      source='options.acceleration'):
    """
    Solve Craig's via-point LSPB; InfeasibleError when blends cannot fit.

    :param times: (N,) strictly increasing waypoint times.
    :param positions: (N, n) waypoint positions.
    :param accelerations: (N, n) blend acceleration magnitudes (> 0).
    :param source: the request field the accelerations came from, named in errors.
    """
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    magnitudes = np.asarray(accelerations, dtype=float)
    tolerance = 1e-12 * max(1.0, times[-1] - times[0])
    profile = _solve(times, positions, magnitudes)
    if _feasible(profile, tolerance):
        return _clean(profile)
    # Smallest common scale of every acceleration that fits all blends (all blend times shrink
    # as accelerations grow, so feasibility is monotone in the scale).
    low, high = 1.0, 2.0
    while not _feasible(_solve(times, positions, magnitudes * high), tolerance):
        low, high = high, high * 2
    for _ in range(SCALE_BISECTIONS):
        middle = 0.5 * (low + high)
        if _feasible(_solve(times, positions, magnitudes * middle), tolerance):
            high = middle
        else:
            low = middle
    _raise_overlap(profile, times, positions, magnitudes, high, joint_names, source)


def _raise_overlap(profile, times, positions, magnitudes, scale, joint_names, source):
    """Raise InfeasibleError naming the waypoint, its acceleration and the minimum that fits."""
    count = len(times)
    durations = np.diff(times)
    deltas = np.diff(positions, axis=0)
    if profile is None:
        # An end blend has no real solution: |a| < 2|Δ|/t_d² (or 4|Δ|/t_d² for one segment).
        factor = 4 if count == 2 else 2
        ends = ((0, 0),) if count == 2 else ((0, 0), (count - 1, count - 2))
        worst = None
        for row, segment in ends:
            need = factor * np.abs(deltas[segment]) / durations[segment] ** 2
            ratio = need / magnitudes[row]
            j = int(np.argmax(ratio))
            if worst is None or ratio[j] > worst[0]:
                worst = (ratio[j], row, segment, j, need[j])
        _, row, segment, j, need = worst
        raise InfeasibleError(
            f"{source} at waypoints[{row}] of joint '{joint_names[j]}' is "
            f'{magnitudes[row, j]:.6g}: moving {deltas[segment, j]:.6g} from '
            f'waypoints[{segment}] to waypoints[{segment + 1}] in {durations[segment]:.6g} s '
            f'needs at least {factor}|Δ|/t_d² = {need:.6g}; the minimum acceleration that fits '
            f'every blend there is {magnitudes[row, j] * scale:.6g}'
        )
    segment, j = np.unravel_index(np.argmin(profile.linear_durations),
                                  profile.linear_durations.shape)
    # Blame the longer of the two blends on the overlapping segment.
    row = segment if profile.blend_times[segment, j] >= profile.blend_times[segment + 1, j] \
        else segment + 1
    raise InfeasibleError(
        f"blends of joint '{joint_names[j]}' at waypoints[{segment}] and waypoints[{segment + 1}] "
        f'overlap (linear duration {profile.linear_durations[segment, j]:.6g} s < 0): '
        f'{source} at waypoints[{row}] is {magnitudes[row, j]:.6g}, the minimum '
        f'acceleration needed there is {magnitudes[row, j] * scale:.6g} (all accelerations '
        f'scaled by {scale:.6g})'
    )


def _clean(profile):
    """Clip round-off negatives of linear durations to exactly zero (a pure triangle)."""
    return ViaBlendProfile(profile.times, profile.positions, profile.blend_times,
                           profile.blend_accelerations, profile.linear_velocities,
                           np.maximum(profile.linear_durations, 0.0))


def blend_accelerations(request):
    """
    (N, n) blend acceleration magnitudes from ``options.acceleration`` or the limits.

    ``options.acceleration``: a scalar (every point and joint), (n,) per joint, or (N, n) per
    waypoint and joint. Without it, ``limits.max_acceleration`` (the smaller of it and
    ``|limits.min_acceleration|``) is used.
    """
    count, n = len(request.waypoints), request.n_joints
    value = LspbViaOptions.parse(request).acceleration
    if value is None:
        if request.limits.max_acceleration is None:
            raise InvalidInputError(
                f"options.acceleration is missing: method '{request.method}' needs a blend "
                'acceleration per joint (or per waypoint and joint), or limits.max_acceleration'
            )
        per_joint = np.minimum(request.limits.max_acceleration,
                               -request.limits.lower_acceleration())
        return np.broadcast_to(per_joint, (count, n)).copy()
    array = finite_array(value, 'options.acceleration')
    if array.ndim == 0 or array.shape == (n,):
        array = np.broadcast_to(array, (count, n)).copy()
    elif array.shape != (count, n):
        raise InvalidInputError(
            f'options.acceleration has shape {array.shape}: give a scalar, one value per joint '
            f'({n}) or one row per waypoint ({count}, {n})'
        )
    bad = array <= 0
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InvalidInputError(
            f"options.acceleration at waypoints[{i}] of joint '{request.joint_names[j]}' is "
            f'{array[i, j]}: must be > 0'
        )
    return array


def lspb_via_profile(request):
    """Return the :class:`ViaBlendProfile` of an ``lspb_via`` request (N >= 2 timed waypoints)."""
    options = LspbViaOptions.parse(request)
    request.require_waypoints(2)
    times = request.require_times()
    require_rest(request)
    source = ('options.acceleration' if options.acceleration is not None
              else 'limits.max_acceleration')
    return via_blend_profile(times, request.positions, blend_accelerations(request),
                             request.joint_names, source=source)


def trajectory_from_via_profile(profile, joint_names, method='lspb_via'):
    """Degree-2 trajectory: start blend, lines, blends centred on each via time, end blend."""
    times = profile.times
    switch_times, accelerations, states = [], [], []
    for j in range(len(joint_names)):
        blend = profile.blend_times[:, j]
        q = profile.positions[:, j]
        line = profile.linear_velocities[:, j]
        starts = np.concatenate([[times[0]], times[1:-1] - blend[1:-1] / 2,
                                 [times[-1] - blend[-1]]])
        ends = np.concatenate([[times[0] + blend[0]], times[1:-1] + blend[1:-1] / 2,
                               [times[-1]]])
        # Interleave blend (start, end) pairs: [s0, e0, s1, e1, ..., sN, eN] with the linear
        # parts between e_k and s_{k+1} at zero acceleration.
        switches = np.column_stack([starts, ends]).ravel()
        accel = np.zeros(len(switches) - 1)
        accel[0::2] = profile.blend_accelerations[:, j]
        # The state at each switch, from the waypoint it belongs to (no sum over the pieces
        # before it): both lines at an interior via pass through it at its time, so a blend
        # there starts at q_i - v_in b_i / 2 and ends at q_i + v_out b_i / 2; the start blend
        # leaves q_0 at rest and ends at q_0 + a_0 b_0^2 / 2, the end blend starts at
        # q_N - v b_N / 2 and comes to rest at q_N.
        start_positions = np.concatenate([[q[0]], q[1:-1] - line[:-1] * blend[1:-1] / 2,
                                          [q[-1] - line[-1] * blend[-1] / 2]])
        end_positions = np.concatenate([
            [q[0] + 0.5 * profile.blend_accelerations[0, j] * blend[0] ** 2],
            q[1:-1] + line[1:] * blend[1:-1] / 2, [q[-1]]])
        start_velocities = np.concatenate([[0.0], line])
        end_velocities = np.concatenate([line, [0.0]])
        states.append((np.column_stack([start_positions, end_positions]).ravel(),
                       np.column_stack([start_velocities, end_velocities]).ravel()))
        switch_times.append(switches)
        accelerations.append(accel)
    return trajectory_from_accelerations(
        joint_names, profile.positions[0], switch_times, accelerations,
        method=method, waypoint_times=times.copy(), switch_states=states)


def plan_lspb_via(request):
    """
    Plan an ``lspb_via`` request: see the module docstring for the maths.

    With two waypoints only the first row of ``options.acceleration`` is used (the move is
    the symmetric trapezoid of eq. 7.21).
    """
    return trajectory_from_via_profile(lspb_via_profile(request), request.joint_names,
                                       request.method)
