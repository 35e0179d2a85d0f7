"""
Input checks shared by every method: finite numbers, shapes, increasing times.

Each raises :class:`InvalidInputError` with the field name, the value and the rule.
"""

import numpy as np

from .errors import InvalidInputError


def float_array(value, field):
    """
    Return ``value`` as a float ndarray (inf and NaN kept), or name the field.

    Strings, booleans and None are not numbers here, nor an integer beyond the float range.
    """
    if value is None:
        raise InvalidInputError(f'{field} must be numbers, got None')
    if isinstance(value, np.ndarray) and value.dtype.kind == 'f':
        array = value if value.dtype == float else value.astype(float)
    else:
        try:
            raw = np.asarray(value)
            # Strings and booleans are not numbers here, although numpy would convert them
            # (a list of them only: mixed with numbers, numpy has made them numbers already).
            if raw.dtype.kind not in 'fiuO' or (
                    raw.dtype.kind == 'O' and any(x is None for x in raw.flat)):
                raise TypeError
            array = raw.astype(float, copy=False)
        except (TypeError, ValueError):
            raise InvalidInputError(f'{field} must be numbers, got {value!r}') from None
        except OverflowError:  # an integer beyond the float range (YAML and JSON read them)
            raise InvalidInputError(
                f'{field} has a number beyond the float range (|value| about 1.8e308 at most)'
            ) from None
    return array


def finite_array(value, field, *, shape=None, ndim=None):
    """
    ``value`` as a float ndarray, checked finite and (optionally) of ``shape`` / ``ndim``.

    ``shape`` entries of None match any length.
    """
    array = float_array(value, field)
    if ndim is not None and array.ndim != ndim:
        raise InvalidInputError(f'{field} must have {ndim} dimension(s), got shape {array.shape}')
    if shape is not None:
        if array.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(array.shape, shape)
        ):
            want_text = '(' + ', '.join('any' if s is None else str(s) for s in shape) + ')'
            raise InvalidInputError(f'{field} must have shape {want_text}, got {array.shape}')
    if np.isfinite(array).all():
        return array
    bad = ~np.isfinite(array)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        index = '' if not where else f'[{where[0] if len(where) == 1 else where}]'
        raise InvalidInputError(
            f'{field}{index} is {array[where]}: must be finite (no NaN or inf)'
        )
    return array


def joint_vector(value, field, joint_names):
    """
    Return a finite per-joint vector of ``len(joint_names)``.

    A scalar is broadcast to every joint.
    """
    array = finite_array(value, field)
    if array.ndim == 0:
        return np.full(len(joint_names), float(array))
    if array.shape != (len(joint_names),):
        count = (f'{array.size} values' if array.ndim == 1
                 else f'shape {array.shape}')
        raise InvalidInputError(
            f'{field} has {count}: expected {len(joint_names)} '
            f'(one per joint of {list(joint_names)})'
        )
    return array


def positive_joint_vector(value, field, joint_names, *, allow_zero=False):
    """As :func:`joint_vector`, each entry > 0 (or >= 0): the error names the joint."""
    array = joint_vector(value, field, joint_names)
    bad = array < 0 if allow_zero else array <= 0
    if bad.any():
        j = int(np.argmax(bad))
        rule = '>= 0' if allow_zero else '> 0'
        raise InvalidInputError(
            f"{field} of joint '{joint_names[j]}' is {array[j]}: must be {rule}"
        )
    return array


def increasing_times(times, field='times'):
    """Return a finite 1-D array of strictly increasing times."""
    array = finite_array(times, field, ndim=1)
    if (array[1:] > array[:-1]).all():
        return array
    steps = np.diff(array)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0))
        raise InvalidInputError(
            f'{field}[{k + 1}] = {array[k + 1]} is not after {field}[{k}] = {array[k]}: '
            'times must be strictly increasing'
        )
    return array


def joint_names_list(joint_names, field='joint_names'):
    """Return a non-empty list of unique, non-empty joint names."""
    if isinstance(joint_names, str) or not hasattr(joint_names, '__iter__'):
        raise InvalidInputError(f'{field} must be a list of names, got {joint_names!r}')
    names = list(joint_names)
    if names and all(type(name) is str and name for name in names) and (
            len(set(names)) == len(names)):
        return names
    if not names:
        raise InvalidInputError(f'{field} is empty: at least one joint is needed')
    for k, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise InvalidInputError(f'{field}[{k}] is {name!r}: must be a non-empty string')
    seen = set()
    for name in names:
        if name in seen:
            raise InvalidInputError(f"{field} names joint '{name}' twice: names must be unique")
        seen.add(name)
    return names
