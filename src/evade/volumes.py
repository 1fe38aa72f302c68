"""Protected volumes: the cylinders the detect-and-avoid field judges separation by.

A :class:`ProtectedVolume` is a vertical cylinder about the ownship: an intruder
is inside when, at the same instant, its horizontal distance is below
``horizontal_m`` **and** its vertical distance below ``vertical_m`` (the
half-height). One object serves every block that needs it: the cost's
proximity penalty is shaped to it, the supervisor alerts on the time to
entering it, the metrics and the campaigns count its losses
(``../shared/REFERENCE.md``, "Separation thresholds").

Named presets (:data:`VOLUMES`):

==============  ====================  =================  ========================================
name            horizontal            half-height        source
==============  ====================  =================  ========================================
``collision``   5 m                   5 m                the paper's 5 m collision, as a cylinder
``snmac``       50 ft (15.24 m)       15 ft (4.572 m)    small-UAS NMAC (MIT LL, Weinert et al.)
``nmac``        500 ft (152.4 m)      100 ft (30.48 m)   TCAS MOPS NMAC
``f3442``       2000 ft (609.6 m)     250 ft (76.2 m)    small-UAS well clear, ASTM F3442
``do365``       0.66 nmi (1222.3 m)   450 ft (137.16 m)  DO-365 DWC, without its modified tau
==============  ====================  =================  ========================================

(The paper's collision itself stays a 3-D distance below the scenario's
``collision_radius``; the ``collision`` cylinder encloses that sphere.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ConfigError, close_key_hint
from .frames import FEET, NAUTICAL_MILE


@dataclass(frozen=True)
class ProtectedVolume:
    """A cylinder: inside when horizontal < ``horizontal_m`` and vertical < ``vertical_m``."""

    name: str
    horizontal_m: float  # m, radius
    vertical_m: float  # m, half-height
    note: str = ""

    def to_dict(self) -> dict:
        return {"name": self.name, "horizontal_m": self.horizontal_m,
                "vertical_m": self.vertical_m, "note": self.note}

    def grown(self, margin: float) -> ProtectedVolume:
        """The volume with both dimensions times ``1 + margin``."""
        return ProtectedVolume(f"{self.name}+{margin:g}", self.horizontal_m * (1.0 + margin),
                               self.vertical_m * (1.0 + margin), self.note)

    def margin_of(self, horizontal: float, vertical: float) -> float:
        """``max(horizontal / R, |vertical| / H)``: >= 1 outside the cylinder."""
        return max(horizontal / self.horizontal_m, abs(vertical) / self.vertical_m)


VOLUMES: dict[str, ProtectedVolume] = {
    "collision": ProtectedVolume("collision", 5.0, 5.0, "the paper's 5 m collision radius"),
    "snmac": ProtectedVolume("snmac", 50 * FEET, 15 * FEET,
                             "small-UAS NMAC (MIT LL, Weinert et al. 2022), 50 ft / 15 ft"),
    "nmac": ProtectedVolume("nmac", 500 * FEET, 100 * FEET, "TCAS MOPS NMAC, 500 ft / 100 ft"),
    "f3442": ProtectedVolume("f3442", 2000 * FEET, 250 * FEET,
                             "small-UAS well clear, ASTM F3442, 2000 ft / 250 ft"),
    "do365": ProtectedVolume("do365", 0.66 * NAUTICAL_MILE, 450 * FEET,
                             "DO-365 DWC 0.66 nmi / 450 ft; the modified-tau 35 s part is not "
                             "modelled (pure cylinder, conservative)"),
}
"""Named protected volumes (module doc)."""


def protected_volume(spec, field: str = "volume") -> ProtectedVolume:
    """A :class:`ProtectedVolume` from a name of :data:`VOLUMES`, ``"H,V"`` [m], ``(H, V)``
    or a volume. Raises :class:`ConfigError` naming ``field`` for anything else."""
    if isinstance(spec, ProtectedVolume):
        return spec
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key in VOLUMES:
            return VOLUMES[key]
        parts = [p.strip() for p in key.split(",")]
        if len(parts) != 2:
            known = ", ".join(VOLUMES)
            hint = close_key_hint(key, VOLUMES, list_known=False)
            raise ConfigError(field, f"unknown volume {spec!r}{hint}: use one of {known} or H,V in "
                                     "metres")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ConfigError(field, f"H,V must be two numbers in metres, not {spec!r}") \
                from None
    elif isinstance(spec, (tuple, list)) and len(spec) == 2 and not any(
            isinstance(v, bool) for v in spec):
        try:
            values = [float(v) for v in spec]
        except (TypeError, ValueError):
            raise ConfigError(field, f"H,V must be two numbers, not {spec!r}") from None
    else:
        raise ConfigError(field, f"not a protected volume: {spec!r}")
    h, v = values
    if not (math.isfinite(h) and math.isfinite(v) and h > 0 and v > 0):
        raise ConfigError(field, "H and V must be finite and > 0 (metres)")
    return ProtectedVolume(f"custom {h:g} m / {v:g} m", h, v, "custom cylinder")
