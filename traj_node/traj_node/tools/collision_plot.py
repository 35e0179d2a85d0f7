r"""
PNGs of collision-free motion: the robot among its obstacles, and the C-space picture.

- :func:`plot_scene`: the obstacles and the robot's collision shapes at a few instants of
  the trajectory (light to dark as time goes on), with the path of the last link's origin,
  seen from above (x-y) and, when the robot leaves its base plane, from the front (y-z).
  Each shape is drawn as the convex hull of its outline points projected on the view's
  plane, which is exact for boxes and a faithful footprint for the others; a sphere is the
  circle of its radius about its projected centre, in every view.
- :func:`plot_cspace`: for two joints, the configuration space on a grid, the cells whose
  configuration collides shaded (the C-obstacles :math:`\mathcal{QO}`, Spong ch. 5), the
  planned (timed) path over them, and the straight joint-space line from start to goal
  for comparison. Other joints are held at their start values.

matplotlib is imported inside the functions (Agg backend), as in :mod:`.plot`.
"""

import numpy as np

FRAMES = 7
GRID = 181


def _circle(radius, count=48):
    """(count, 2) points on a circle of ``radius`` about the origin."""
    angle = np.linspace(0, 2 * np.pi, count, endpoint=False)
    return radius * np.column_stack([np.cos(angle), np.sin(angle)])


def _outline(shape, count=24):
    """(m, 3) points whose convex hull is the shape (box corners, cylinder rims)."""
    if shape.kind == 'box':
        half = 0.5 * np.asarray(shape.dimensions)
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return signs * half
    if shape.kind == 'cylinder':
        radius, length = shape.dimensions
        ring = np.column_stack([_circle(radius, count), np.zeros(count)])
        return np.concatenate([ring + [0, 0, -0.5 * length], ring + [0, 0, 0.5 * length]])
    return shape.vertices


def _footprint(shape, pose, plane=(0, 1)):
    """
    Return the (k, 2) convex polygon of the shape at ``pose`` (4, 4) projected on a plane.

    The plane is that of the two base axes ``plane`` (0 = x, 1 = y, 2 = z). A sphere projects
    onto the circle of its radius about its projected centre, whatever the view and pose.
    """
    from scipy.spatial import ConvexHull

    if shape.kind == 'sphere':
        return pose[list(plane), 3] + _circle(shape.dimensions[0])
    points = (_outline(shape) @ pose[:3, :3].T + pose[:3, 3])[:, list(plane)]
    try:
        hull = ConvexHull(points)
    except Exception:  # a degenerate (flat) outline: draw its points' bounding segment
        return points
    return points[hull.vertices]


def _figure():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def plot_scene(trajectory, scene, path, title=None, frames=FRAMES):
    """
    Write the view of ``trajectory`` among ``scene``'s obstacles to ``path``.

    The view is from above (x-y), and for a robot that moves out of its base plane also from
    the front (y-z).
    """
    from matplotlib.patches import Polygon

    plt = _figure()
    robot = scene.robot
    columns = [trajectory.joint_names.index(name) for name in robot.joint_names]
    times = np.linspace(trajectory.start_time, trajectory.end_time, frames)
    poses = robot.element_transforms(trajectory(times)[:, columns])
    planar = np.ptp(poses[..., 2, 3]) < 0.02 if poses.size else True
    views = [((0, 1), 'x', 'y')] + ([] if planar else [((1, 2), 'y', 'z')])
    figure, axes = plt.subplots(1, len(views), figsize=(6.4 * len(views), 6.0), squeeze=False)
    tip = len(robot.link_names) - 1
    dense = np.linspace(trajectory.start_time, trajectory.end_time, 400)
    tip_path = robot.link_frames(trajectory(dense)[:, columns])[:, tip, :3, 3]
    colours = plt.cm.Blues(np.linspace(0.35, 1.0, frames))
    try:
        for axis, (plane, first, second) in zip(axes[0], views):
            for obstacle in scene.obstacles:
                outline = _footprint(obstacle.shape, obstacle.pose, plane)
                axis.add_patch(Polygon(outline, closed=True, facecolor='tab:red', alpha=0.25,
                                       edgecolor='none', zorder=1))
                # The outline above the robot's shapes: an obstacle behind the arm still shows.
                axis.add_patch(Polygon(outline, closed=True, facecolor='none',
                                       edgecolor='tab:red', lw=1.5, zorder=3))
                axis.annotate(obstacle.name, obstacle.pose[list(plane), 3], ha='center',
                              va='center', fontsize=8)
            for k in range(frames):
                for e, element in enumerate(robot.elements):
                    axis.add_patch(Polygon(_footprint(element.shape, poses[k, e], plane),
                                           closed=True, facecolor=colours[k], alpha=0.5,
                                           edgecolor=colours[k], zorder=2))
            axis.plot(tip_path[:, plane[0]], tip_path[:, plane[1]], 'k--', lw=1,
                      label=f"path of '{robot.link_names[tip]}'")
            axis.set_aspect('equal')
            axis.autoscale_view()
            axis.set_xlabel(f'{first} [m]'), axis.set_ylabel(f'{second} [m]')
            axis.grid(True, alpha=0.3)
            axis.legend(loc='lower left', fontsize='small')
            axis.set_title('from above' if plane == (0, 1) else 'from the front (along x)')
        figure.suptitle(title or f'{trajectory.method}: {trajectory.duration:.3g} s, '
                                 f'{frames} instants (light to dark)')
        figure.tight_layout()
        figure.savefig(path, dpi=90)
    finally:
        plt.close(figure)
    return path


def cspace_grid(scene, joint_names, hold, joints=(0, 1), grid=GRID, bounds=None):
    """
    Return where configuration ``hold`` collides with two of its joints swept over a grid.

    ``(axes (2, grid), collides (grid, grid))``: configuration ``hold`` (n,) with joints
    ``joints`` swept over ``bounds`` (2, 2) (default their position limits, else ±pi);
    ``collides[i, k]`` for joint a at ``axes[0][i]`` and joint b at ``axes[1][k]``.
    """
    robot = scene.robot
    hold = np.asarray(hold, dtype=float)
    if bounds is None:
        limits = np.array([robot.position_limits[robot.joint_names.index(joint_names[j])]
                           for j in joints])
        bounds = np.where(np.isfinite(limits), limits, [[-np.pi, np.pi]] * 2)
    axes = [np.linspace(low, high, grid) for low, high in bounds]
    A, B = np.meshgrid(*axes, indexing='ij')
    q = np.tile(hold, (A.size, 1))
    q[:, joints[0]], q[:, joints[1]] = A.ravel(), B.ravel()
    columns = [joint_names.index(name) for name in robot.joint_names]
    collides = np.concatenate([scene.in_collision(q[k:k + 4096][:, columns])
                               for k in range(0, len(q), 4096)])
    return axes, collides.reshape(A.shape)


def plot_cspace(trajectory, scene, path, title=None, joints=(0, 1), grid=GRID):
    """Write the C-space picture of ``trajectory`` (joints ``joints``) to ``path``."""
    plt = _figure()
    names = trajectory.joint_names
    start = trajectory(trajectory.start_time)
    goal = trajectory(trajectory.end_time)
    axes, collides = cspace_grid(scene, names, start, joints, grid)
    figure, axis = plt.subplots(figsize=(6.4, 6.0))
    try:
        axis.pcolormesh(axes[0], axes[1], collides.T, cmap='Greys', vmin=0, vmax=1.6,
                        shading='nearest')
        dense = trajectory(np.linspace(trajectory.start_time, trajectory.end_time, 800))
        a, b = joints
        axis.plot([start[a], goal[a]], [start[b], goal[b]], ':', color='tab:red',
                  label='straight line')
        axis.plot(dense[:, a], dense[:, b], color='tab:blue', lw=2, label='planned path')
        waypoints = trajectory(trajectory.waypoint_times)
        axis.plot(waypoints[:, a], waypoints[:, b], 'o', color='tab:blue', ms=4)
        axis.plot(start[a], start[b], 's', color='tab:green', label='start')
        axis.plot(goal[a], goal[b], '*', color='tab:orange', ms=12, label='goal')
        axis.set_xlabel(f'{names[a]} [rad]'), axis.set_ylabel(f'{names[b]} [rad]')
        axis.set_aspect('equal')
        axis.legend(loc='lower left', fontsize='small')
        axis.set_title(title or f'C-space: obstacles shaded ({grid} x {grid} grid)')
        figure.tight_layout()
        figure.savefig(path, dpi=90)
    finally:
        plt.close(figure)
    return path
