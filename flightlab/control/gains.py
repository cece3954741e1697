"""Gain sets as TOML data files, chosen by name (``paper``, ``tuned``, ``pd``) or path."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from flightlab.errors import ConfigError

PRESETS = ("paper", "tuned", "pd")
DEFAULT_GAINS = {"bs-smc": "tuned", "pd": "pd"}
"""Gain set used when none is given, per controller."""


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


@dataclass(frozen=True)
class PDGains:
    """Cascaded PD gains: outer [1/s^2, 1/s] per axis, inner attitude and yaw."""

    kp_xy: float
    kd_xy: float
    kp_z: float
    kd_z: float
    kp_att: float
    kd_att: float
    kp_yaw: float
    kd_yaw: float
    tilt_limit_deg: float


@dataclass(frozen=True)
class GainSet:
    """A named gain set for one controller."""

    name: str
    controller: str
    description: str
    source: str
    backstepping: BacksteppingGains | None = None
    sliding_mode: SlidingModeGains | None = None
    pd: PDGains | None = None


def _build(cls, table: dict[str, Any], where: str, source: str):
    try:
        return cls(**table)
    except TypeError as exc:
        raise ConfigError(source, f"[{where}]: {exc}") from None


def parse_gains(text: str, source: str) -> GainSet:
    """Parse a gain-set TOML document (see control/presets/*.toml for the format)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, f"not valid TOML ({exc})") from None
    controller = doc.get("controller")
    if controller not in ("bs-smc", "pd"):
        raise ConfigError(source, f"'controller' must be 'bs-smc' or 'pd', not {controller!r}")
    common = dict(name=str(doc.get("name", Path(source).stem)), controller=controller,
                  description=str(doc.get("description", "")), source=source)
    if controller == "pd":
        return GainSet(**common, pd=_build(PDGains, doc.get("pd", {}), "pd", source))
    bs = dict(doc.get("backstepping", {}))
    for axis in ("x", "y"):
        bs[axis] = _build(ChainGains, bs.get(axis, {}), f"backstepping.{axis}", source)
    yaw = bs.pop("yaw", {})
    bs["yaw_alpha"], bs["yaw_k"] = yaw.get("alpha"), yaw.get("k")
    gains = GainSet(**common,
                    backstepping=_build(BacksteppingGains, bs, "backstepping", source),
                    sliding_mode=_build(SlidingModeGains, doc.get("sliding_mode", {}), "sliding_mode", source))
    if gains.backstepping.lyapunov_weights not in ("paper", "consistent"):
        raise ConfigError(source, "backstepping.lyapunov_weights must be 'paper' or 'consistent'")
    if gains.sliding_mode.form not in ("paper", "feedforward"):
        raise ConfigError(source, "sliding_mode.form must be 'paper' or 'feedforward'")
    smc = gains.sliding_mode
    if smc.surface not in ("terminal", "nonsingular"):
        raise ConfigError(source, "sliding_mode.surface must be 'terminal' or 'nonsingular'")
    if not 0 < smc.p < smc.q:
        raise ConfigError(source, "sliding_mode needs 0 < p < q")
    if smc.surface == "nonsingular" and not 2 * smc.p < smc.q:
        raise ConfigError(source, "sliding_mode.surface = 'nonsingular' needs p/q < 1/2 "
                                  "(surface exponent q/(q-p) between 1 and 2)")
    return gains


def load_gains(name_or_path: str | Path) -> GainSet:
    """A preset by name (``paper``, ``tuned``, ``pd``) or a gain-set TOML file."""
    if str(name_or_path) in PRESETS:
        text = resources.files("flightlab.control").joinpath(f"presets/{name_or_path}.toml").read_text()
        return parse_gains(text, f"preset:{name_or_path}")
    path = Path(name_or_path)
    if not path.is_file():
        raise ConfigError(path, f"no such gain file (presets: {', '.join(PRESETS)})")
    return parse_gains(path.read_text(), str(path))
