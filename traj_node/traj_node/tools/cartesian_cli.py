"""
``traj-plan cartesian REQUEST.yaml``: a Cartesian request planned through a URDF chain.

Request (docs/cartesian.md)::

    robot: {urdf: arm.urdf, base_link: base_link, tip_link: tool0}  # path (relative to the
                                                                    # request file) or XML text
    start_positions: [...]                  # the chain's joints, base to tip
    segments:                               # from the start pose onward
      - {type: line, pose: {position: [x, y, z], orientation: [x, y, z, w]}, blend_radius: 0.02}
      - {type: circle, interim: {position: [...]}, pose: {...}}     # or centre: + axis:
    limits: {max_linear_velocity, max_linear_acceleration, max_angular_velocity,
             max_angular_acceleration, [max_linear_jerk, max_angular_jerk]}
    time_law: quintic                       # cubic | quintic | lspb | ruckig | velocity_profile
                                            # | jerk_limited_profile
    period_s: 0.01                          # optional: IK sample period
    joint_limits: {max_velocity: [...], max_acceleration: [...]}    # optional, per joint
    track_orientation: true                 # optional (default: chains with >= 6 joints)

Output: the ``plan`` fields plus ``tip_positions``, ``tip_orientations`` (FK at each output
sample), ``max_position_deviation`` (m), ``max_orientation_deviation`` (rad) and
``path_length``. ``--stretch`` slows the plan to meet the joint limits; ``--plot`` draws the
3-D path (ideal and by FK) and the joint positions and velocities.
"""

import os
import sys

import numpy as np

from ..cartesian.goal import plan_cartesian_path
from ..cartesian.poses import continuous_quaternions, quaternion
from ..cartesian.robot_model import RobotModel
from ..core import InvalidInputError

REQUEST_FIELDS = ('robot', 'start_positions', 'segments', 'limits', 'time_law', 'period_s',
                  'joint_limits', 'track_orientation')
SEGMENT_FIELDS = ('type', 'pose', 'interim', 'centre', 'axis', 'blend_radius')
POSE_FIELDS = ('position', 'orientation')
ROBOT_FIELDS = ('urdf', 'base_link', 'tip_link')


def _known(mapping, known, field, what):
    """Raise InvalidInputError naming ``field.<key>`` for the first unknown key of ``mapping``."""
    unknown = sorted(set(mapping) - set(known), key=str)
    if unknown:
        raise InvalidInputError(
            f"{field}.{unknown[0]} is not {what} (known: {', '.join(known)})")


def _mapping(value, field):
    if not isinstance(value, dict):
        raise InvalidInputError(f'{field} must be a mapping, got {value!r}')
    return value


def _point(value, field):
    """Return the position list of a point given as ``{position: [...]}`` or as the list itself."""
    if isinstance(value, dict):
        _known(value, ('position',), field, 'a point field')
        if 'position' not in value:
            raise InvalidInputError(f'{field}.position is missing')
        return value['position']
    return value


def load_chain(robot, request_dir):
    """Load the KinematicChain of ``robot`` ({urdf, base_link, tip_link})."""
    robot = _mapping(robot, 'robot')
    _known(robot, ROBOT_FIELDS, 'robot', 'a robot field')
    for key in ROBOT_FIELDS:
        if robot.get(key) is None or robot.get(key) == '':
            raise InvalidInputError(f'robot.{key} is missing')
        if not isinstance(robot[key], str):
            what = 'a URDF file path or XML text' if key == 'urdf' else 'a link name'
            raise InvalidInputError(f'robot.{key} is {robot[key]!r}: must be {what} (a string)')
    urdf = robot['urdf']
    if not urdf.lstrip().startswith('<') and not os.path.isabs(urdf):
        urdf = os.path.join(request_dir, urdf)
    return RobotModel.from_urdf(urdf).chain(robot['base_link'], robot['tip_link'])


def segment_specs(segments):
    """Request segments → the specs of :func:`traj_node.cartesian.goal.build_paths`."""
    if not isinstance(segments, list) or not segments:
        raise InvalidInputError('segments must be a non-empty list of line/circle segments')
    specs = []
    for k, segment in enumerate(segments):
        field = f'segments[{k}]'
        segment = _mapping(segment, field)
        _known(segment, SEGMENT_FIELDS, field, 'a segment field')
        target = _mapping(segment.get('pose'), f'{field}.pose')
        _known(target, POSE_FIELDS, f'{field}.pose', 'a pose field')
        if 'position' not in target:
            raise InvalidInputError(f'{field}.pose.position is missing')
        specs.append({
            'type': segment.get('type', 'line'),
            'position': target['position'],
            'orientation': target.get('orientation'),
            'interim': None if segment.get('interim') is None else _point(
                segment['interim'], f'{field}.interim'),
            'centre': None if segment.get('centre') is None else _point(
                segment['centre'], f'{field}.centre'),
            'axis': segment.get('axis'),
            'blend_radius': segment.get('blend_radius', 0.0),
        })
    return specs


def plan_request(data, request_dir, *, stretch=False):
    """``(chain, CartesianResult)`` of a parsed Cartesian request mapping."""
    data = _mapping(data, 'request')
    unknown = sorted(set(data) - set(REQUEST_FIELDS))
    if unknown:
        raise InvalidInputError(
            f"{unknown[0]} is not a Cartesian request field (known: {', '.join(REQUEST_FIELDS)})")
    for key in ('robot', 'start_positions', 'segments', 'limits'):
        if key not in data:
            raise InvalidInputError(f'{key} is missing from the Cartesian request')
    chain = load_chain(data['robot'], request_dir)
    result = plan_cartesian_path(
        chain, data['start_positions'], segment_specs(data['segments']),
        cartesian_limits=_mapping(data['limits'], 'limits'),
        joint_limits=data.get('joint_limits'), period_s=data.get('period_s', 0.01),
        time_law=data.get('time_law', 'quintic'), scale_infeasible_timing=stretch,
        track_orientation=data.get('track_orientation'))
    return chain, result


def cartesian_result(chain, result, t):
    """Return the ``plan`` result mapping at ``t`` plus the Cartesian fields."""
    from .cli import trajectory_result

    output = trajectory_result(result.trajectory, t)
    tips = chain.forward(np.atleast_2d(result.trajectory(np.asarray(t, float))))
    output['tip_positions'] = tips[:, :3, 3].tolist()
    output['tip_orientations'] = continuous_quaternions(quaternion(tips[:, :3, :3])).tolist()
    output['max_position_deviation'] = result.max_position_deviation
    output['max_orientation_deviation'] = result.max_orientation_deviation
    output['path_length'] = result.path_length
    return output


def plot_cartesian(result, path, title=None):
    """
    PNG: the 3-D path (ideal and by FK) beside the joint positions and velocities.

    A ``path`` that cannot be written raises InvalidInputError naming ``--plot``
    (:func:`traj_node.tools.plot.check_plot_path`), before anything is drawn.
    """
    from .plot import check_plot_path, save_figure

    check_plot_path(path, '--plot')
    import matplotlib

    matplotlib.use('Agg')  # files only, never a window
    import matplotlib.pyplot as plt

    sample = result.trajectory.sample(result.t)
    figure = plt.figure(figsize=(13, 6), constrained_layout=True)
    grid = figure.add_gridspec(2, 2, width_ratios=[1.1, 1])
    space = figure.add_subplot(grid[:, 0], projection='3d')
    ideal, tips = result.path_positions, result.tip_positions
    space.plot(ideal[:, 0], ideal[:, 1], ideal[:, 2], 'k--', linewidth=1, label='path')
    space.plot(tips[:, 0], tips[:, 1], tips[:, 2], linewidth=2, label='tip (FK)')
    space.scatter(*tips[0], color='green', label='start')
    space.scatter(*tips[-1], color='red', label='end')
    space.set_xlabel('x [m]'), space.set_ylabel('y [m]'), space.set_zlabel('z [m]')
    space.legend(loc='upper left')
    for row, (values, label) in enumerate(((sample.positions, 'position'),
                                           (sample.velocities, 'velocity'))):
        axis = figure.add_subplot(grid[row, 1])
        for j, name in enumerate(result.trajectory.joint_names):
            axis.plot(result.t, values[:, j], label=name)
        axis.set_ylabel(label), axis.grid(True, alpha=0.3)
        if row == 0:
            axis.legend(fontsize='small', ncol=2)
        else:
            axis.set_xlabel('t [s]')
    figure.suptitle(title or f'{result.trajectory.method}: {result.trajectory.duration:.4g} s, '
                             f'deviation {result.max_position_deviation:.2g} m')
    try:
        save_figure(figure, path, '--plot', dpi=90)
    finally:
        plt.close(figure)
    return path


def run(args, stdout=None):
    """Run the ``cartesian`` subcommand (args: request, times, dt, format, plot, stretch)."""
    from .cli import load_request_file, sample_times, write_result

    stdout = sys.stdout if stdout is None else stdout
    data = load_request_file(args.request)
    chain, result = plan_request(data, os.path.dirname(os.path.abspath(args.request)),
                                 stretch=bool(getattr(args, 'stretch', False)))
    t = sample_times(result.trajectory, args.times, args.dt)
    output = cartesian_result(chain, result, t)
    if args.plot:
        plot_cartesian(result, args.plot,
                       title=f'cartesian {os.path.basename(args.request)}: '
                             f'{result.trajectory.duration:.4g} s')
    write_result(output, args.format, stdout)
    return 0
