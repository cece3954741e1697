"""Gain sets as TOML data files, chosen by name (``fair-bs-smc``, ``fair-pd``, ``paper``, ``tuned``, ``pd``) or path."""
from __future__ import annotations

from dataclasses import dataclass, make_dataclass, replace
from importlib import resources
from pathlib import Path

from flightlab.config import Field, Schema, build, check, parse_toml, read_text, schema_of
from flightlab.errors import ConfigError
from flightlab.registry import PX4_GAINS, SIMULATED, controller as controller_spec

PRESETS = ("fair-bs-smc", "fair-pd", "paper", "tuned", "pd", "px4-default", "px4-x500")
"""Shipped gain sets: ``fair-*`` from the tuning protocol (docs/tuning.md), ``paper`` (Table 1
as printed), ``tuned`` (placed at chosen hover poles), ``pd`` (tuned by step response),
``px4-default`` (PX4's parameter defaults) and ``px4-x500`` (those, the rate loops' global gain
scaled to the authority of PX4's reference airframe: :mod:`flightlab.control.px4.reference_airframe`)."""
INTEGRAL_SETTINGS = ("off", "on")
"""A gain set's ``integral``: without (the paper's laws) or with integral action."""

DEFAULT_GAINS = {name: controller_spec(name).default_gains for name in SIMULATED}
"""Gain set used when none is given, per controller (the registry's ``default_gains``)."""


@dataclass(frozen=True)
class ChainGains:
    """Gains of one backstepping chain (paper Table 1 names)."""

    alpha1: float
    k1: float
    alpha2: float
    k2: float
    alpha3: float
    k3: float


@dataclass(frozen=True)
class BacksteppingGains:
    """Backstepping gains for x-theta, y-phi and yaw, with the guards of a real flight.

    Attributes
    ----------
    x, y : ChainGains
    yaw_alpha, yaw_k : float
        alpha_psi [1/s], k_psi [1/s].
    lyapunov_weights : str
        ``consistent`` or ``paper`` (see :func:`~flightlab.control.backstepping.lyapunov_weights`).
    tilt_saturation_deg : float
        The virtual input sin(zeta) saturates smoothly at sin(this) [deg].
    thrust_filter_s : float
        Time constant of the low-pass on the SMC thrust used inside m/u [s].
    thrust_floor : float
        Floor of that thrust as a fraction of m g.
    angle_limit_deg : float
        |zeta| is clipped to this inside the law [deg].
    heading_frame : bool
        Rotate horizontal errors into the yaw frame.
    ki : float
        Integral action of the x and y chains [1/s] (used with ``integral = "on"``): each chain
        acts on ``e + ki int(e) dt`` and its rate ``e' + ki e``, so a constant disturbance leaves
        no position offset.
    integral_limit : float
        Bound of ``ki int(e) dt`` [m] (anti-windup).
    """

    x: ChainGains
    y: ChainGains
    yaw_alpha: float
    yaw_k: float
    lyapunov_weights: str
    tilt_saturation_deg: float
    thrust_filter_s: float
    thrust_floor: float
    angle_limit_deg: float
    heading_frame: bool
    ki: float = 0.0
    integral_limit: float = 2.0


@dataclass(frozen=True)
class SlidingModeGains:
    """Sliding-mode altitude gains (see :mod:`flightlab.control.sliding_mode`).

    Attributes
    ----------
    form : str
        ``paper`` (eq. 18) or ``feedforward``.
    rho : float
        Switching gain [m/s^2].
    R : float
        Surface gain.
    p, q : int
        Exponent p/q of the surface (paper: 1/3).
    eps : float
        Regularisation of |xi1| [m] (terminal surface only).
    boundary_layer : float
        Phi in the units of S ([m/s] terminal, [m] nonsingular); 0 for sign(S). Phi > 0 is
        practical sliding mode (bounded error, not finite-time).
    cos_floor : float
        Floor of cos(theta) cos(phi).
    surface : str
        ``terminal`` (the paper's eq. 9) or ``nonsingular`` (Feng, Yu and Man 2002; needs
        p/q < 1/2).
    ki : float
        Integral sliding surface [1/s] (used with ``integral = "on"``, feedforward form): the
        surface of ``xi1 + ki int(xi1) dt`` and ``xi2 + ki xi1``, whose equivalent control
        cancels ``ki xi2``; a constant disturbance leaves no altitude offset.
    integral_limit : float
        Bound of ``ki int(xi1) dt`` [m] (anti-windup).
    """

    form: str
    rho: float
    R: float
    p: int
    q: int
    eps: float
    boundary_layer: float
    cos_floor: float
    surface: str = "terminal"
    ki: float = 0.0
    integral_limit: float = 2.0


@dataclass(frozen=True)
class PDGains:
    """Cascaded PD gains: outer [1/s^2, 1/s] per axis, inner attitude and yaw.

    With ``integral = "on"``, a PX4-style velocity-loop integrator per axis: the PD's acceleration
    is ``a_ref + kd (v_sp - v)`` with the velocity setpoint ``v_sp = v_ref - (kp / kd) e``, and
    ``I' = ki kd (v_sp - v)`` is added to it (``ki_xy``, ``ki_z`` [1/s]), bounded by
    ``integral_limit`` [m/s^2].
    """

    kp_xy: float
    kd_xy: float
    kp_z: float
    kd_z: float
    kp_att: float
    kd_att: float
    kp_yaw: float
    kd_yaw: float
    tilt_limit_deg: float
    ki_xy: float = 0.0
    ki_z: float = 0.0
    integral_limit: float = 3.0


Px4Gains = make_dataclass("Px4Gains", [(name, float) for name in PX4_GAINS], frozen=True)
Px4Gains.__module__ = __name__   # importable by name: gain sets are pickled to worker processes
Px4Gains.__doc__ = """PX4 parameters of the simulated cascade (:data:`flightlab.registry.PX4_GAINS`), by their
PX4 names and in PX4's units (deg, deg/s, normalised thrust and torque, Hz)."""


@dataclass(frozen=True)
class GainSet:
    """A named gain set for one controller; ``integral`` (``on`` or ``off``) switches the integral
    action of the bs-smc and pd laws."""

    name: str
    controller: str
    description: str
    source: str
    integral: str = "off"
    backstepping: BacksteppingGains | None = None
    sliding_mode: SlidingModeGains | None = None
    pd: PDGains | None = None
    px4: Px4Gains | None = None


_CHAIN = schema_of(ChainGains)
_COMMON: Schema = {"name": Field(str, required=False), "controller": Field(str, choices=SIMULATED),
                   "description": Field(str, required=False),
                   "integral": Field(str, required=False, choices=INTEGRAL_SETTINGS)}
SECTION_SCHEMAS: dict[str, Schema] = {
    "backstepping": schema_of(BacksteppingGains, x=_CHAIN, y=_CHAIN, yaw_alpha=None, yaw_k=None,
                              yaw={"alpha": Field(float), "k": Field(float)},
                              lyapunov_weights=Field(str, choices=("consistent", "paper"))),
    "sliding_mode": schema_of(SlidingModeGains, form=Field(str, choices=("paper", "feedforward")),
                              surface=Field(str, required=False, choices=("terminal", "nonsingular"))),
    "pd": schema_of(PDGains),
    "px4": schema_of(Px4Gains),
}
"""The layout of each gain-set section (a field of :class:`GainSet`)."""
GAIN_SCHEMAS: dict[str, Schema] = {
    name: {**_COMMON, **{s: SECTION_SCHEMAS[s] for s in controller_spec(name).gain_sections}} for name in SIMULATED}
"""The layout of a gain-set TOML file, per controller: its registry ``gain_sections`` (see
control/presets/*.toml)."""


def _backstepping(section: dict, source: str) -> BacksteppingGains:
    bs = dict(section)
    x, y, yaw = bs.pop("x"), bs.pop("y"), bs.pop("yaw")
    return build(BacksteppingGains, bs, x=build(ChainGains, x), y=build(ChainGains, y),
                 yaw_alpha=float(yaw["alpha"]), yaw_k=float(yaw["k"]))


def _sliding_mode(section: dict, source: str) -> SlidingModeGains:
    sliding_mode = build(SlidingModeGains, section)
    if not 0 < sliding_mode.p < sliding_mode.q:
        raise ConfigError(source, "sliding_mode: needs 0 < p < q")
    if sliding_mode.surface == "nonsingular" and not 2 * sliding_mode.p < sliding_mode.q:
        raise ConfigError(source, "sliding_mode.surface = 'nonsingular' needs p/q < 1/2 "
                                  "(surface exponent q/(q-p) between 1 and 2)")
    return sliding_mode


_SECTION_BUILDERS = {"backstepping": _backstepping, "sliding_mode": _sliding_mode,
                     "pd": lambda section, source: build(PDGains, section),
                     "px4": lambda section, source: build(Px4Gains, section)}


INTEGRAL_GAINS = {"bs-smc": (("backstepping", "ki"), ("sliding_mode", "ki")), "pd": (("pd", "ki_xy"), ("pd", "ki_z"))}
"""By controller: the gain-set fields (section, name) its integral action needs positive."""

INTEGRAL_SUFFIX = "+integral"
"""Appended to a gain set's name or path: that set with its integral action switched on
(``fair-pd+integral``). A simulated log records the name, so its replay uses the same laws."""


def _integral(integral: str, controller: str, sections: dict, source: str) -> str:
    """``integral`` once checked: "on" needs a controller with integral gains, all positive, and
    for bs-smc the feed-forward form (the integral surface's equivalent control enters through it)."""
    if integral == "off":
        return integral
    if controller not in INTEGRAL_GAINS:
        raise ConfigError(source, f"integral: {controller!r} has no integral action to switch on "
                                  f"(only {', '.join(INTEGRAL_GAINS)})")
    if controller == "bs-smc" and sections["sliding_mode"].form != "feedforward":
        raise ConfigError(source, "integral = 'on' needs sliding_mode.form = 'feedforward'")
    unset = [f"{sec}.{name}" for sec, name in INTEGRAL_GAINS[controller] if not getattr(sections[sec], name) > 0.0]
    if unset:
        raise ConfigError(source, f"integral = 'on' needs positive integral gains: {', '.join(unset)}")
    return integral


def parse_gains(text: str, source: str) -> GainSet:
    """Parse and check a gain-set TOML document (see control/presets/*.toml for the format)."""
    doc = parse_toml(text, source)
    named = {"controller": doc["controller"]} if "controller" in doc else {}
    check(named, {"controller": _COMMON["controller"]}, source)   # it picks the schema of the rest
    controller = doc["controller"]
    check(doc, GAIN_SCHEMAS[controller], source)
    sections = {s: _SECTION_BUILDERS[s](doc[s], source) for s in controller_spec(controller).gain_sections}
    integral = _integral(doc.get("integral", "off"), controller, sections, source)
    return GainSet(name=doc.get("name", Path(source).stem), controller=controller,
                   description=doc.get("description", ""), source=source, integral=integral, **sections)


def with_integral(gains: GainSet) -> GainSet:
    """``gains`` with its integral action on, named with :data:`INTEGRAL_SUFFIX` (``gains`` itself
    if it is on already).

    Raises
    ------
    ConfigError
        As for ``integral = "on"`` in the set's file: no integral action, or an integral gain that
        is not positive.
    """
    if gains.integral == "on":
        return gains
    sections = {s: getattr(gains, s) for s in controller_spec(gains.controller).gain_sections}
    _integral("on", gains.controller, sections, gains.source)
    return replace(gains, name=gains.name + INTEGRAL_SUFFIX, integral="on")


def integral_as_asked(gains: GainSet, integral: str | None) -> GainSet:
    """``gains`` as an ``--integral`` option asks: as it is (None), with its integral action on
    (``"on"``: :func:`with_integral`), or checked to have it off (``"off"``).

    Raises
    ------
    ConfigError
        ``integral`` is none of :data:`INTEGRAL_SETTINGS`, the set cannot switch its integral
        action on, or it has it on where ``"off"`` is asked.
    """
    if integral is None:
        return gains
    if integral not in INTEGRAL_SETTINGS:
        raise ConfigError(None, f"--integral: expected {' or '.join(INTEGRAL_SETTINGS)}, got {integral!r}")
    if integral == "on":
        return with_integral(gains)
    if gains.integral == "on":
        raise ConfigError(gains.source, f"--integral off: the gain set {gains.name!r} has its integral action on")
    return gains


def load_gains(name_or_path: str | Path) -> GainSet:
    """A preset by name (:data:`PRESETS`) or a gain-set TOML file; either followed by
    :data:`INTEGRAL_SUFFIX`: that set with its integral action on (:func:`with_integral`)."""
    text = str(name_or_path)
    if text.endswith(INTEGRAL_SUFFIX) and text not in PRESETS and not Path(text).exists():
        return with_integral(load_gains(text[:-len(INTEGRAL_SUFFIX)]))
    if str(name_or_path) in PRESETS:
        text = resources.files("flightlab.control").joinpath(f"presets/{name_or_path}.toml").read_text()
        return parse_gains(text, f"preset:{name_or_path}")
    path = Path(name_or_path)
    if not path.exists():
        raise ConfigError(path, f"no such gain file (presets: {', '.join(PRESETS)})")
    return parse_gains(read_text(path, "gain file"), str(path))
