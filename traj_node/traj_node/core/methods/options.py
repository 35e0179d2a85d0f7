"""
Typed method options: one frozen dataclass per method, each field declared with its rule.

A method's options class derives from :class:`MethodOptions` and declares each option with
:func:`option` (its default, a rule and one line of help). :meth:`MethodOptions.parse` reads a
request's ``options`` mapping into an instance: an unknown key, or a value its rule refuses,
is an :class:`InvalidInputError` naming ``options.<name>``, the value and the rule. The same
declarations give the CLI's ``--help`` and the documentation's method table.
"""

from dataclasses import dataclass, field, fields
import math

import numpy as np

from ..errors import InvalidInputError
from ..validation import joint_vector, positive_joint_vector


class Rule:
    """How one option's value is checked; ``text`` describes the accepted values."""

    text = 'any value'

    def check(self, value, name, joint_names):
        """
        Return the checked value of ``options.<name>``.

        Raises InvalidInputError naming it otherwise.
        """
        return value


class Choice(Rule):
    """One of the values ``choices``."""

    def __init__(self, *choices):
        self.choices = choices
        self.text = ' | '.join(choices)

    def check(self, value, name, joint_names):
        if not isinstance(value, str) or value not in self.choices:
            raise InvalidInputError(
                f"options.{name} is {value!r}: must be one of {', '.join(self.choices)}")
        return value


class Number(Rule):
    """A finite number >= ``minimum`` (> with ``strict``), at most ``maximum`` when given."""

    def __init__(self, minimum=0.0, *, strict=False, maximum=None, unit=''):
        self.minimum, self.strict, self.maximum, self.unit = minimum, strict, maximum, unit
        if maximum is not None:
            self.text = f"number in {'(' if strict else '['}{minimum:g}, {maximum:g}]"
        else:
            self.text = f"number {'>' if strict else '>='} {minimum:g}"
        if unit:
            self.text += f' ({unit})'

    def check(self, value, name, joint_names):
        of = f' of {self.unit}' if self.unit else ''
        try:
            if isinstance(value, (str, bytes)):
                raise TypeError  # '1' is text, not a number (as for the per-joint options)
            number = float(value)
        except (TypeError, ValueError):
            raise InvalidInputError(f'options.{name} is {value!r}: must be a number{of}') from None
        except OverflowError:  # an integer beyond the float range: too large for any rule
            number = math.inf if value > 0 else -math.inf
        low_ok = number > self.minimum if self.strict else number >= self.minimum
        high_ok = self.maximum is None or number <= self.maximum
        if isinstance(value, bool) or not math.isfinite(number) or not (low_ok and high_ok):
            if self.maximum is not None:
                low = '(' if self.strict else '['
                rule = f'in {low}{self.minimum:g}, {self.maximum:g}]'
                raise InvalidInputError(f'options.{name} is {value!r}: must be {rule}')
            rule = f"{'>' if self.strict else '>='} {self.minimum:g}"
            raise InvalidInputError(
                f'options.{name} is {value!r}: must be a finite number{of} {rule}')
        return number


class Integer(Rule):
    """An integer in [``minimum``, ``maximum``] (no upper bound when None)."""

    def __init__(self, minimum=0, maximum=None):
        self.minimum, self.maximum = minimum, maximum
        self.text = (f'integer in [{minimum}, {maximum}]' if maximum is not None
                     else f'integer >= {minimum}')

    def check(self, value, name, joint_names):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
                self.minimum <= value and (self.maximum is None or value <= self.maximum)):
            raise InvalidInputError(f'options.{name} is {value!r}: must be an {self.text}')
        return int(value)


class Boolean(Rule):
    text = 'true | false'

    def check(self, value, name, joint_names):
        if not isinstance(value, bool):
            raise InvalidInputError(f'options.{name} is {value!r}: must be true or false')
        return value


class PerJoint(Rule):
    """A finite per-joint vector (a scalar is broadcast), each entry > 0 with ``positive``."""

    def __init__(self, *, positive=True):
        self.positive = positive
        self.text = 'per-joint number' + (' > 0' if positive else '')

    def check(self, value, name, joint_names):
        if self.positive:
            return positive_joint_vector(value, f'options.{name}', joint_names)
        return joint_vector(value, f'options.{name}', joint_names)


class Passed(Rule):
    """A value the method itself reads and checks (a scene, a robot description, ...)."""

    def __init__(self, text):
        self.text = text


def option(default, rule, description):
    """
    Declare a field of a :class:`MethodOptions` dataclass.

    ``default`` (None: the method decides, as ``description`` says), the :class:`Rule` and one
    line of help.
    """
    return field(default=default, metadata={'rule': rule, 'description': description})


@dataclass(frozen=True)
class OptionInfo:
    """One declared option, for help texts and tables."""

    name: str
    default: object
    accepts: str
    description: str


@dataclass(frozen=True)
class MethodOptions:
    """
    Base of every method's options; a method without options uses it as is.

    ``given`` is the set of option names the request gave (a method may need to tell a
    default from an explicit value, e.g. to reject an option that does not apply).
    """

    given: frozenset = field(default=frozenset(), repr=False, compare=False)

    @classmethod
    def declared(cls):
        """Return the :class:`OptionInfo` of every option, in declaration order."""
        return [OptionInfo(f.name, f.default, f.metadata['rule'].text, f.metadata['description'])
                for f in fields(cls) if 'rule' in f.metadata]

    @classmethod
    def parse(cls, request):
        """
        Return the checked options of ``request`` (a :class:`PlanRequest`).

        A key that is not declared is rejected (no silent fallback); a value of None is the
        default.
        """
        given = request.options
        if not given:
            defaults = cls.__dict__.get('_defaults')
            if defaults is None:
                defaults = cls()
                setattr(cls, '_defaults', defaults)
            return defaults
        rules = {f.name: f.metadata['rule'] for f in fields(cls) if 'rule' in f.metadata}
        unknown = sorted(set(given) - set(rules))
        if unknown:
            raise InvalidInputError(
                f"options.{unknown[0]} is not an option of method '{request.method}' "
                f"(known: {', '.join(sorted(rules)) or 'none'})"
            )
        values = {name: rules[name].check(value, name, request.joint_names)
                  for name, value in given.items() if value is not None}
        return cls(given=frozenset(values), **values)

    @classmethod
    def for_via_velocities(cls, given):
        """
        Return the options that make the method pass the vias of a timed request as given.

        Options that make the method pass the vias of a timed request with the velocities
        the request gives (``given``) or, without them, with continuous velocities.

        Empty for a method that needs no option for it (see ``Capabilities``).
        """
        return {}
