"""Typed identities of every signal: rail inputs, force inputs, states and outputs.

A :class:`Signal` says what a signal is (its kind), where it is (shoe 1-4 and axis x/y, or
neither) and its SI unit; its name (``delta_x1_m``, ``acc_floor_y_m_s2``...) is derived
from those fields by the constructors here and never parsed back. Code that needs the shoe,
axis or unit of a named signal looks the name up with :func:`signal`.

Shoes (paper's numbering): 1 top-left, 2 bottom-left, 3 top-right, 4 bottom-right.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ModelError

__all__ = ["Signal", "signal", "SIGNALS", "SHOES", "AXES", "BELOW", "RAIL_SIDE", "SHOE_KINDS",
           "BODY_LOAD_SIGNALS", "at_shoe", "shoe_signal", "body_signal", "coordinate", "velocity_state",
           "COORDINATE_SIGNALS"]

SHOES: tuple[int, ...] = (1, 2, 3, 4)
AXES: tuple[str, ...] = ("x", "y")
#: the bottom shoe on the same rail below each top shoe
BELOW: dict[int, int] = {1: 2, 3: 4}
#: the guide rail each shoe runs on (shoes 1 and 2 on the left one, 3 and 4 on the right)
RAIL_SIDE: dict[int, str] = {1: "left", 2: "left", 3: "right", 4: "right"}

#: readable unit of each unit code
UNIT_TEXT: dict[str, str] = {"m": "m", "m_s": "m/s", "m_s2": "m/s^2", "rad": "rad",
                             "rad_s": "rad/s", "N": "N", "N_m": "N m"}


@dataclass(frozen=True)
class Signal:
    """What a signal is, where it acts, and its unit.

    Attributes
    ----------
    name : str
        Derived from the other fields by the constructors of this module.
    kind : str
        E.g. ``"rail"``, ``"force"``, ``"delta"`` (stroke), ``"acc_floor"``, ``"roller"``.
    unit : str
        SI unit code: ``"m"``, ``"m_s"``, ``"m_s2"``, ``"rad"``, ``"rad_s"``, ``"N"``.
    axis : str or None
        ``"x"`` or ``"y"`` (None for a rotation).
    shoe : int or None
        1-4 for a signal at a shoe, else None.
    derivative : bool
        The time derivative of the coordinate ``kind`` (a velocity state).
    """

    name: str
    kind: str
    unit: str
    axis: str | None = None
    shoe: int | None = None
    derivative: bool = False

    @property
    def location(self) -> str:
        """``"x1"`` for axis x at shoe 1, ``"x"`` for an axis only, ``""`` for neither."""
        return f"{self.axis or ''}{self.shoe or ''}"


def _check(axis: str | None, shoe: int | None) -> None:
    if axis is not None and axis not in AXES:
        raise ModelError(f"axis {axis!r}: choose one of {', '.join(AXES)}")
    if shoe is not None and shoe not in SHOES:
        raise ModelError(f"shoe {shoe!r}: choose one of {', '.join(map(str, SHOES))}")


def shoe_signal(kind: str, axis: str, shoe: int, unit: str, derivative: bool = False) -> Signal:
    """A signal at one shoe and axis: name ``{kind}_{axis}{shoe}[_dot]_{unit}``.

    Parameters
    ----------
    kind : str
        What it is (``"rail"``, ``"delta"``, ``"roller"``...).
    axis : str
        ``"x"`` or ``"y"``.
    shoe : int
        1-4.
    unit : str
        SI unit code (see :class:`Signal`).
    derivative : bool
        True for the rate of the coordinate (a velocity state).

    Returns
    -------
    Signal

    Examples
    --------
    >>> shoe_signal("delta", "x", 1, "m").name
    'delta_x1_m'
    """
    _check(axis, shoe)
    dot = "_dot" if derivative else ""
    return Signal(f"{kind}_{axis}{shoe}{dot}_{unit}", kind, unit, axis, shoe, derivative)


def body_signal(kind: str, unit: str, axis: str | None = None, derivative: bool = False) -> Signal:
    """A signal of the car body: name ``{kind}[_{axis}][_dot]_{unit}``.

    Parameters
    ----------
    kind : str
        What it is (``"x"``, ``"yaw"``, ``"acc_floor"``...).
    unit : str
        SI unit code.
    axis : str, optional
        ``"x"`` or ``"y"``, for a signal along an axis that ``kind`` does not name.
    derivative : bool
        True for the rate of the coordinate.

    Returns
    -------
    Signal

    Examples
    --------
    >>> body_signal("acc_floor", "m_s2", "x").name
    'acc_floor_x_m_s2'
    """
    _check(axis, None)
    name = kind + (f"_{axis}" if axis else "") + ("_dot" if derivative else "") + f"_{unit}"
    return Signal(name, kind, unit, axis, None, derivative)


#: kinds of signal at a shoe and their SI unit: rail displacement (input), force input (the
#: command, with a lagged motor), force after the motor's lag, the controller's request before
#: saturation, car point, roller, stroke (car point minus roller) and its rate, car point
#: velocity and acceleration
SHOE_KINDS: dict[str, str] = {"rail": "m", "force": "N", "motor_force": "N", "command": "N",
                              "car": "m", "roller": "m", "delta": "m", "delta_rate": "m_s",
                              "vel": "m_s", "acc": "m_s2"}


def at_shoe(kind: str, axis: str, shoe: int) -> Signal:
    """The signal of kind ``kind`` (a key of :data:`SHOE_KINDS`) at one shoe and axis.

    Parameters
    ----------
    kind : str
        E.g. ``"rail"``, ``"force"``, ``"delta"`` (stroke), ``"motor_force"``.
    axis : str
        ``"x"`` or ``"y"``.
    shoe : int
        1-4.

    Returns
    -------
    Signal

    Examples
    --------
    >>> at_shoe("delta_rate", "y", 3).name
    'delta_rate_y3_m_s'
    """
    if kind not in SHOE_KINDS:
        raise ModelError(f"signal kind {kind!r} at a shoe: choose one of {', '.join(SHOE_KINDS)}")
    return shoe_signal(kind, axis, shoe, SHOE_KINDS[kind])


def _translation(axis: str) -> Signal:
    """Car translation along ``axis`` (named ``x_m``: the kind is the axis)."""
    return Signal(f"{axis}_m", axis, "m", axis)


#: the 13 generalised coordinates, in the model's order
COORDINATE_SIGNALS: tuple[Signal, ...] = (
    _translation("x"), _translation("y"),
    body_signal("yaw", "rad"), body_signal("pitch", "rad"), body_signal("tilt", "rad"),
    *(at_shoe("roller", ax, i) for ax in AXES for i in SHOES),
)


def coordinate(index: int) -> Signal:
    """The generalised coordinate at ``index`` (0-12) of the model's ``q``.

    Parameters
    ----------
    index : int
        Position in ``q``.

    Returns
    -------
    Signal
    """
    return COORDINATE_SIGNALS[index]


def velocity_state(c: Signal) -> Signal:
    """The velocity state of coordinate ``c`` (``x_m`` -> ``x_dot_m_s``).

    Parameters
    ----------
    c : Signal
        A coordinate (unit ``m`` or ``rad``).

    Returns
    -------
    Signal
    """
    unit = {"m": "m_s", "rad": "rad_s"}[c.unit]
    if c.shoe is not None:
        return shoe_signal(c.kind, c.axis, c.shoe, unit, derivative=True)
    return Signal(f"{c.kind}_dot_{unit}", c.kind, unit, c.axis, None, True)


#: body loads on the car at its centre of mass (inputs: forces along x, y and moments about
#: x, y, z), in the order of the model's body-load vector
BODY_LOAD_SIGNALS: tuple[Signal, ...] = (
    body_signal("body_force", "N", "x"), body_signal("body_force", "N", "y"),
    body_signal("body_moment_x", "N_m"), body_signal("body_moment_y", "N_m"),
    body_signal("body_moment_z", "N_m"))


def _registry() -> dict[str, Signal]:
    every = list(COORDINATE_SIGNALS) + [velocity_state(c) for c in COORDINATE_SIGNALS]
    every += list(BODY_LOAD_SIGNALS)
    every += [body_signal("acc_cg", "m_s2", ax) for ax in AXES]
    every += [body_signal("acc_floor", "m_s2", ax) for ax in AXES]
    every += [at_shoe(kind, ax, i) for kind in SHOE_KINDS if kind != "roller"
              for ax in AXES for i in SHOES]
    return {s.name: s for s in every}


#: every signal of the model by name
SIGNALS: dict[str, Signal] = _registry()


def signal(name: str) -> Signal:
    """The identity of the signal called ``name``.

    Parameters
    ----------
    name : str
        A state, input or output name of the model (e.g. ``"delta_x1_m"``).

    Returns
    -------
    Signal

    Raises
    ------
    ModelError
        If no signal of the model has that name.
    """
    try:
        return SIGNALS[name]
    except KeyError:
        raise ModelError(f"no signal of the model is called {name!r}") from None
