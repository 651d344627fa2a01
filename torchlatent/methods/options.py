"""A method's options, declared once: default, type, allowed values and help text.

The one declaration serves every way in: the Python API (``make_method(..., kappa=2.0)``), the
YAML config (``method.mi_gplvm.kappa``), the CLI's ``--help`` and the configuration reference
of the docs. :meth:`Option.check` is the only check of an option's type and range.

    >>> OPTIONS = {"kappa": Option(1.0, "UCB exploration weight (beta = kappa^2)", low=0.0),
    ...            "weighting": Option("sqrt", "Y_MI = W M^(1/2) or W M", choices=("sqrt", "linear"))}
    >>> Option(1.0, "...", low=0.0).check("mi-gplvm", "kappa", 2)
    2.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Option:
    """One option of a method.

    Args:
        default: its value when not given; its type (bool, int, float or str) is the option's type
            (an int is accepted for a float option).
        help: one line for ``--help`` and the configuration reference.
        choices: the values allowed, or None for any value of the type.
        low, high: inclusive bounds of a number, or None; ``low_open`` makes ``low`` exclusive.
        before: for an option added with a default that changes what a method does, the value
            that reproduces a run stored before it existed (a callable: of that run's stored
            options); None: the default does.
    """

    default: bool | int | float | str
    help: str = ""
    choices: tuple | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    before: object = None

    def __post_init__(self):
        if not isinstance(self.default, (bool, int, float, str)):
            raise ValueError(f"Option default must be a bool, int, float or str, got {self.default!r}")
        if self.choices is not None:
            object.__setattr__(self, "choices", tuple(self.choices))

    @property
    def kind(self) -> str:
        """``"bool"``, ``"int"``, ``"float"`` or ``"str"``."""
        return type(self.default).__name__

    def check(self, method: str, key: str, value):
        """``value`` checked and converted (int -> float for a float option).

        Raises:
            ValueError: naming the option and the method, for a value of the wrong type, outside
                the choices or out of range.
        """
        where = f"option {key!r} of method {method!r}"
        if isinstance(self.default, bool):
            if not isinstance(value, bool):
                raise ValueError(f"{where} must be true or false, got {value!r}")
        elif isinstance(self.default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{where} must be a finite number, got {value!r}")
            value = float(value)
        elif isinstance(self.default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{where} must be an integer, got {value!r}")
        elif not isinstance(value, str):
            raise ValueError(f"{where} must be a string, got {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ValueError(f"{where} must be one of {list(self.choices)}, got {value!r}")
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            raise ValueError(f"{where} must be {'>' if self.low_open else '>='} {self.low:g}, got {value!r}")
        if self.high is not None and value > self.high:
            raise ValueError(f"{where} must be <= {self.high:g}, got {value!r}")
        return value

    def describe(self) -> str:
        """``float >= 0, default 1.0``: the type, the values allowed and the default, in words."""
        allowed = self.kind
        if self.choices is not None:
            allowed = " | ".join(str(c) for c in self.choices)
        else:
            if self.low is not None:
                allowed += f" {'>' if self.low_open else '>='} {self.low:g}"
            if self.high is not None:
                allowed += f" {',' if self.low is not None else ''} <= {self.high:g}".replace(" ,", ",")
        return f"{allowed}, default {self.default!r}"


def as_option(declared) -> Option:
    """An :class:`Option` as declared, or a plain default (a user's shorthand) made into one."""
    return declared if isinstance(declared, Option) else Option(declared)
