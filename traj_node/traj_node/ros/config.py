"""
The node's configuration as plain data: :class:`NodeConfig`, generated from the schema.

NodeConfig has a field per direct parameter of :data:`.schema.SCHEMA` (its name, type and
default), a record per group of :data:`.schema.GROUPS` (``diagnostics``: a Thresholds), and
the :data:`DERIVED_FIELDS` that make_config (:mod:`.parameters`) computes from several
parameters: a parameter added to the schema is a field here with no other edit.

Kept apart from :mod:`.parameters` (which declares and reads the parameters through rclpy) so
that it imports no rclpy: a NodeConfig travels with every plan into the planning worker, and
unpickling it there must not load the ROS client library.
"""

import dataclasses

import numpy as np

from . import schema
from ..core import Limits

# The fields make_config computes from several parameters, or parses from one: name ->
# (type, default; schema.NO_DEFAULT for one always given). The parameters each comes from are
# the schema's entries with that ``field`` and ``derived``.
DERIVED_FIELDS = {
    # Velocity, acceleration, jerk and position limits: the max_* parameters, the
    # joint_limits.* ones, joint_limits_file and robot_description, with the scalings.
    'limits': (Limits, schema.NO_DEFAULT),
    # (n,) float array, or None: the stream then starts from the first joint_states.
    'initial_positions': (np.ndarray, None),
    # {max_linear_velocity, max_linear_acceleration, max_angular_velocity,
    # max_angular_acceleration}: the Cartesian limits under the node's or Pilz's names.
    'cartesian_limits': (dict, schema.NO_DEFAULT),
    # The collision scene of scene_file (traj_node.collision.Scene, plain data: it pickles
    # into the planning worker) or None; see traj_node.ros.obstacles.
    'scene': (object, None),
    # The joint names of the comma-separated simulate_stuck_joints.
    'simulate_stuck_joints': (tuple, ()),
}


def _period_s(self):
    """Return the streaming period, s."""
    return 1.0 / self.control_rate


def _position_limits(self):
    """
    Return the position bounds, (n, 2) lower/upper (+-inf where unlimited).

    Read from ``limits``, which carries them so that check_limits covers them: the bounds
    are one fact.
    """
    n = len(self.joint_names)
    lower, upper = self.limits.min_position, self.limits.max_position
    return np.column_stack([np.full(n, -np.inf) if lower is None else lower,
                            np.full(n, np.inf) if upper is None else upper]).astype(float)


def _with_position_limits(self, position_limits):
    """Return a copy whose ``limits`` have the position bounds ``position_limits`` (n, 2)."""
    bounds = np.asarray(position_limits, dtype=float).reshape(-1, 2)
    return dataclasses.replace(self, limits=dataclasses.replace(
        self.limits, min_position=bounds[:, 0].copy(), max_position=bounds[:, 1].copy()))


def _default(value):
    if value is schema.NO_DEFAULT:
        return dataclasses.field()
    if isinstance(value, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(value)(value))
    return dataclasses.field(default=value)


def config_fields(specs=schema.SCHEMA, groups=None, derived=None):
    """
    Return the ``(name, type, field)`` of the config class of ``specs``, in schema order.

    Each direct parameter gives its field, each group of ``groups`` (default
    :data:`.schema.GROUPS`) one record whose default holds the schema's defaults, and the
    parameters deriving a field of ``derived`` (default :data:`DERIVED_FIELDS`) that field.
    ValueError when a parameter derives an undeclared field, or when a group's record and its
    parameters differ.
    """
    groups = schema.GROUPS if groups is None else groups
    derived = DERIVED_FIELDS if derived is None else derived
    fields, grouped = {}, {}
    for spec in specs:
        nested = None if spec.derived else schema.group_of(spec, groups)
        if spec.field is None:
            continue
        if nested:
            grouped.setdefault(nested[0], {})[nested[1]] = spec.default
            fields.setdefault(nested[0], None)
        elif spec.derived:
            if spec.field not in derived:
                raise ValueError(f'{spec.name} derives {spec.field}: not a derived field')
            fields.setdefault(spec.field, derived[spec.field])
        else:
            fields[spec.name] = (list if spec.kind.array else spec.kind.convert, spec.default)
    result = []
    for name, entry in fields.items():
        if name in grouped:
            record = groups[name]
            differ = set(grouped[name]) ^ {field.name for field in dataclasses.fields(record)}
            if differ:
                raise ValueError(f'{record.__name__} and the {name}.* parameters differ in '
                                 f"{', '.join(sorted(differ))}")
            entry = (record, record(**grouped[name]))
        kind, default = entry
        result.append((name, kind, _default(default)))
    return result


def config_class(specs=schema.SCHEMA, name='NodeConfig', module=__name__, groups=None,
                 derived=None):
    """
    Return a frozen dataclass with the fields of :func:`config_fields`, as NodeConfig is.

    Its fields are keyword-only; it has the ``period_s`` and ``position_limits`` properties,
    and ``with_position_limits(bounds)``. ``module`` and ``name`` are where pickle finds it.
    """
    cls = dataclasses.make_dataclass(
        name, config_fields(specs, groups, derived), frozen=True, kw_only=True,
        namespace={'__module__': module,
                   '__doc__': 'Every parameter value, checked; arrays as numpy (n,).',
                   'period_s': property(_period_s),
                   'position_limits': property(_position_limits),
                   'with_position_limits': _with_position_limits})
    cls.__module__, cls.__qualname__ = module, name
    return cls


NodeConfig = config_class()
