"""
The one joint-state type of the package: positions, velocities and accelerations.

:class:`State` holds one state, (n,) arrays, or N states stacked, (N, n) arrays. The types
that carry more than a state extend it rather than repeat its fields:

- :class:`~traj_node.core.online.Setpoint`: a state the online generator commands, with its
  time and whether a motion is being played;
- :class:`~traj_node.core.request.Waypoint`: a state a request passes through, whose
  velocities and accelerations may be left to the planner (None) and which may carry a time;
- :class:`~traj_node.core.trajectory.Sample`: N states sampled from a trajectory, with their
  times and (on demand) jerks;
- the goal runner's waypoints of a goal in progress (what a resume re-plans).

So code that only needs the state (start a plan from it, compare it, hold it) takes any of
them.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class State:
    """Joint positions, velocities, accelerations: each (n,), or (N, n) for N states."""

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @classmethod
    def at_rest(cls, positions):
        """Return the state at ``positions`` with zero velocities and accelerations."""
        positions = np.array(positions, dtype=float)
        return cls(positions, np.zeros_like(positions), np.zeros_like(positions))

    def copy(self):
        """Return a plain :class:`State` of copies of this state's arrays."""
        return State(np.array(self.positions, dtype=float),
                     np.array(self.velocities, dtype=float),
                     np.array(self.accelerations, dtype=float))

    def lists(self):
        """Return the three fields as lists of floats, the form ruckig's inputs take."""
        return (np.asarray(self.positions).tolist(), np.asarray(self.velocities).tolist(),
                np.asarray(self.accelerations).tolist())
