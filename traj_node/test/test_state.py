"""
One joint-state type: every class that carries positions, velocities and accelerations is a State.

The structural check reads every module's classes with ``ast`` (annotated fields and
``__slots__``), so a new class that repeats the three fields instead of extending
:class:`traj_node.core.State` fails it. The behaviour checks pass one type where another is
expected: a generator's setpoint as a request's start, a sample row as a generator state.
"""

import ast
import importlib
from pathlib import Path

from conftest import JOINTS, LIMITS
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core import (
    InvalidInputError,
    Limits,
    OnlineGenerator,
    plan,
    PlanRequest,
    Sample,
    Setpoint,
    State,
    Waypoint,
)

PACKAGE = Path(__file__).resolve().parents[1] / 'traj_node'
STATE_FIELDS = {'positions', 'velocities', 'accelerations'}


def _declared_fields(node):
    """Names a class body declares as fields: annotated names and ``__slots__`` strings."""
    names = set()
    for statement in node.body:
        if isinstance(statement, ast.AnnAssign) and isinstance(statement.target, ast.Name):
            names.add(statement.target.id)
        elif isinstance(statement, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == '__slots__' for t in statement.targets):
            names.update(e.value for e in ast.walk(statement.value)
                         if isinstance(e, ast.Constant) and isinstance(e.value, str))
    return names


def state_like_classes(root=PACKAGE):
    """Return ``(module, class)`` of every class that declares the three state fields itself."""
    found = []
    for path in sorted(root.rglob('*.py')):
        module = '.'.join(path.relative_to(root.parent).with_suffix('').parts)
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.ClassDef) and STATE_FIELDS <= _declared_fields(node):
                found.append((module, node.name))
    return found


def test_the_only_class_declaring_all_three_state_fields_is_state():
    assert state_like_classes() == [('traj_node.core.state', 'State')]


@pytest.mark.parametrize('module, name', [
    ('traj_node.core.online', 'Setpoint'), ('traj_node.core.request', 'Waypoint'),
    ('traj_node.core.trajectory', 'Sample'), ('traj_node.ros.goal_runner', '_Waypoints'),
    ('traj_node.ros.goal_runner', '_PausedGoal'), ('traj_node.ros.goal_runner', 'JointGoal'),
])
def test_every_type_with_a_joint_state_extends_state(module, name):
    assert issubclass(getattr(importlib.import_module(module), name), State)


def test_a_class_repeating_the_fields_is_found(tmp_path):
    package = tmp_path / 'traj_node'
    package.mkdir()
    (package / 'extra.py').write_text(
        'class Twin:\n    positions: object\n    velocities: object\n'
        '    accelerations: object\n\n\nclass Slotted:\n'
        "    __slots__ = ('positions', 'velocities', 'accelerations')\n")
    assert state_like_classes(package) == [('traj_node.extra', 'Twin'),
                                           ('traj_node.extra', 'Slotted')]


def test_at_rest_and_copy():
    state = State.at_rest([0.1, -0.2])
    assert_allclose(state.velocities, [0.0, 0.0], atol=0)
    assert_allclose(state.accelerations, [0.0, 0.0], atol=0)
    copy = state.copy()
    copy.positions[0] = 5.0
    assert state.positions[0] == 0.1
    assert state.lists() == ([0.1, -0.2], [0.0, 0.0], [0.0, 0.0])


def _moving_setpoint():
    generator = OnlineGenerator(JOINTS, Limits.create(JOINTS, **LIMITS), 0.01, [0.0] * 3)
    generator.retarget([0.8, -0.5, 0.3])
    for _ in range(20):
        setpoint = generator.step()
    assert isinstance(setpoint, Setpoint) and abs(setpoint.velocities).max() > 0.1
    return generator, setpoint


def test_a_setpoint_is_a_start_waypoint_without_its_generator_time():
    generator, setpoint = _moving_setpoint()
    request = PlanRequest.create('ruckig', JOINTS, [setpoint, {'positions': [0.2, 0.2, 0.2]}],
                                 LIMITS)
    start = request.waypoints[0]
    assert start.time is None  # the generator clock is not a waypoint time
    trajectory = plan(request)
    p, v, a, _ = trajectory.at_time(trajectory.start_time)
    assert_allclose(p, setpoint.positions, atol=1e-12)
    assert_allclose(v, setpoint.velocities, atol=1e-12)
    assert_allclose(a, setpoint.accelerations, atol=1e-9)


def test_state_at_plans_and_splices_from_one_state_type():
    generator, _ = _moving_setpoint()
    switch = generator.time + 0.1
    state = generator.state_at(switch)
    assert type(state) is State
    request = PlanRequest.create('ruckig', JOINTS, [state, {'positions': [-0.3, 0.1, 0.0]}],
                                 LIMITS)
    generator.splice(plan(request), switch)
    previous = generator.step()
    while generator.time < switch + 0.05:
        setpoint = generator.step()
        step = np.abs(setpoint.velocities - previous.velocities)
        assert (step <= np.array(LIMITS['max_acceleration']) * 0.01 + 1e-9).all()
        previous = setpoint


def test_a_sample_holds_states_row_by_row():
    _, setpoint = _moving_setpoint()
    request = PlanRequest.create('ruckig', JOINTS, [setpoint, {'positions': [0.0] * 3}], LIMITS)
    trajectory = plan(request)
    sample = trajectory.sample(np.linspace(trajectory.start_time, trajectory.end_time, 5))
    assert isinstance(sample, Sample) and isinstance(sample, State)
    assert sample.positions.shape == (5, 3)
    generator = OnlineGenerator(JOINTS, Limits.create(JOINTS, **LIMITS), 0.01,
                                sample.positions[-1])
    assert_allclose(generator.state.positions, [0.0] * 3, atol=1e-12)


def test_a_waypoint_may_leave_velocities_to_the_planner_but_not_positions():
    waypoint = Waypoint(np.array([0.1, 0.2, 0.3]))
    assert waypoint.velocities is None and waypoint.time is None
    with pytest.raises(InvalidInputError, match=r'waypoints\[1\].positions is missing'):
        PlanRequest.create('quintic', JOINTS, [Waypoint(np.zeros(3), time=0.0),
                                               {'time': 1.0}], LIMITS)
