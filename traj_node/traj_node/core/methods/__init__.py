"""
The planning methods: each one a module that registers itself, found by name.

Adding a method means adding one file. A module in this package (or a module named by an
entry point of the group ``traj_node.methods`` in any installed distribution, for methods
kept outside this package) declares a function ``plan(request) -> Trajectory`` with
:func:`register_method`::

    @register_method("my_method", summary="...", options=MyOptions,
                     capabilities=Capabilities(needs_times=True, ...))
    def plan(request):
        ...

giving its name, a typed options dataclass (:class:`~.options.MethodOptions`: validation and
error messages) and its :class:`Capabilities`. The planner (:func:`traj_node.core.plan`), the
``traj-plan --help`` method list, the node's ``method``/``timed_method`` parameters and the
method table in docs/methods.md read these declarations; callers ask a method about its
capabilities, never about its name.

Method modules are imported on the first look-up. A declaration module stays light: it imports
its implementation (scipy, ruckig, toppra, OMPL) inside ``plan``, so that e.g. toppra is
only loaded when ``topp`` plans.
"""

from dataclasses import dataclass
import importlib
import pkgutil
import sys

from .options import MethodOptions
from ..errors import InvalidInputError

ENTRY_POINT_GROUP = 'traj_node.methods'
CONTINUITY_CLASSES = ('C1', 'C2')
# Modules of this package that are not methods.
_SUPPORT_MODULES = {'options'}


@dataclass(frozen=True)
class Capabilities:
    """
    What a method can do, for callers that must choose how to ask it.

    - ``needs_times``: every waypoint needs a time (else the method times the motion itself);
    - ``accepts_vias``: more than two waypoints (a start, vias, a goal);
    - ``given_via_velocities``: the vias can be passed with the velocities the request gives
      (with the options of ``options.for_via_velocities``);
    - ``continuity``: "C1" (velocity continuous, acceleration may jump) or "C2" (acceleration
      continuous too);
    - ``honours_jerk``: ``limits.max_jerk`` shapes the motion the method times (else the jerk
      limit is only checked afterwards);
    - ``moving_start``: the start may have a non-zero velocity (and acceleration, for C2);
    - ``needs_scene``: the method plans around obstacles, so the caller passes the scene
      (``options.scene``) and the joints' position bounds.
    """

    needs_times: bool
    accepts_vias: bool
    given_via_velocities: bool
    continuity: str
    honours_jerk: bool
    moving_start: bool
    needs_scene: bool = False

    def __post_init__(self):
        if self.continuity not in CONTINUITY_CLASSES:
            raise ValueError(f'continuity is {self.continuity!r}: must be one of '
                             f"{', '.join(CONTINUITY_CLASSES)}")


@dataclass(frozen=True)
class Method:
    """One registered method: its declarations and its planning function."""

    name: str
    summary: str
    options: type
    capabilities: Capabilities
    function: object
    module: str
    implementation: str

    def plan(self, request):
        """Return the method's Trajectory for ``request`` (not yet checked against the limits)."""
        return self.function(request)

    def load(self):
        """
        Import the implementation now.

        A first import during a goal would stall the setpoint stream. Raises ImportError when
        a dependency of the method is missing.
        """
        if self.implementation not in sys.modules:
            importlib.import_module(self.implementation)


_registry = {}
_discovered = False


def register_method(name, *, summary, capabilities, options=MethodOptions,
                    implementation=None):
    """
    Register ``plan(request) -> Trajectory`` as method ``name`` (a decorator).

    :param summary: one line for ``--help`` and the method table.
    :param capabilities: a :class:`Capabilities`.
    :param options: a :class:`~.options.MethodOptions` dataclass (default: no options).
    :param implementation: the module ``plan`` imports on first use (what
        :meth:`Method.load` and the planning worker import ahead of time); default the
        declaring module.
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f'method name {name!r}: must be an identifier')
    if not (isinstance(options, type) and issubclass(options, MethodOptions)):
        raise TypeError(f"options of method '{name}' must be a MethodOptions dataclass")
    if not isinstance(capabilities, Capabilities):
        raise TypeError(f"capabilities of method '{name}' must be a Capabilities")

    def decorator(function):
        module = getattr(function, '__module__', '?')
        known = _registry.get(name)
        if known is not None and known.module != module:
            raise ValueError(f"method '{name}' is registered by {known.module} and {module}")
        _registry[name] = Method(name, summary, options, capabilities, function, module,
                                 implementation or module)
        return function

    return decorator


def _discover():
    """Import every method module of this package, then every entry point of the group."""
    global _discovered
    if _discovered:
        return
    _discovered = True
    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith('_') and info.name not in _SUPPORT_MODULES:
            importlib.import_module(f'{__name__}.{info.name}')
    from importlib.metadata import entry_points

    for entry in entry_points(group=ENTRY_POINT_GROUP):
        if entry.value not in sys.modules:
            entry.load()


def methods():
    """Every registered :class:`Method`, by name (sorted)."""
    _discover()
    return {name: _registry[name] for name in sorted(_registry)}


def method_names():
    """Return the sorted names of every registered method."""
    return list(methods())


def get_method(name):
    """
    Return the :class:`Method` called ``name``.

    Raises InvalidInputError naming the known ones if there is none.
    """
    found = _registry.get(name)
    if found is not None:
        return found
    known = methods()
    if name not in known:
        raise InvalidInputError(f"method '{name}' is unknown (known: {', '.join(known)})")
    return known[name]


__all__ = ['Capabilities', 'Method', 'MethodOptions', 'register_method', 'methods',
           'method_names', 'get_method', 'ENTRY_POINT_GROUP']
