"""Layered rock column: what the bit meets at each depth.

Depths are measured down from the top of the rock sample (m).  A layer has a
thickness (m), an unconfined compressive strength ``ccs_pa`` (Pa), the bit's
sliding-friction coefficient on it ``mu`` (Pessier-Fear "aggressiveness") and an
optional ``founder_doc_m`` (depth of cut per revolution above which cuttings are no
longer cleared, e.g. balling in asphalt; default: the bit's cutter exposure).
Below the last layer the column ends on the sample base: the run treats reaching it
as "bottom of sample" (no rock left to drill).
"""
from __future__ import annotations

from dataclasses import dataclass, field

IN = 0.0254


@dataclass(frozen=True)
class Texture:
    """How a rock breaks under the cutters: the fluctuation of the cutting forces that
    the near-bit strain bridges and accelerometer see (``hil/downhole.py``).

    - ``force_cv``: RMS of the cutting-force fluctuation / mean cutting force;
    - ``chip_mm``: chip (or grain) length: chip events come at ``blades * v / chip``
      per second and each decays over ``chip / v`` (``v`` the cutting speed at 2/3 of
      the bit radius), so the force spectrum's corner scales with RPM / chip length;
    - ``brittleness``: log-normal sigma of the chip sizes: brittle rock breaks in a few
      large chips (spiky forces, high kurtosis), ductile rock in a steady flow;
    - ``torque_ratio``: the torque's fluctuation over the WOB's (1: both follow the
      chips; above 1 for a balling material whose cuttings stick to and tear off the
      bit face, which drags on the torque more than on the weight).
    """
    force_cv: float
    chip_mm: float
    brittleness: float
    torque_ratio: float = 1.0

    def __post_init__(self) -> None:
        if not 0 <= self.force_cv < 1:
            raise ValueError("texture force_cv must be within 0..1")
        if not 0.05 <= self.chip_mm <= 100:
            raise ValueError("texture chip_mm must be within 0.05..100 mm")
        if not 0 <= self.brittleness <= 3:
            raise ValueError("texture brittleness must be within 0..3")
        if not 0.1 <= self.torque_ratio <= 10:
            raise ValueError("texture torque_ratio must be within 0.1..10")


# Cutting textures of the library's materials (modelling assumptions, chosen from how
# each material fails: brittle chipping of ceramics and crystalline rock, grain-scale
# crushing of sandstone, aggregate of granular cement, laminae of shale, plastic flow
# of asphalt and rubber).  The thesis's classifier told its six lab materials apart
# from such vibration signatures (95.6-99.5 %); the numbers are not measurements.
TEXTURES = {
    "rubber": Texture(0.010, 15.0, 0.1),
    "asphalt": Texture(0.045, 4.0, 0.7, torque_ratio=2.5),     # balling (founder at 0.3 mm/rev)
    "soft_cement": Texture(0.035, 1.0, 0.3),
    "granular_cement": Texture(0.090, 5.0, 0.8),
    "shale": Texture(0.030, 10.0, 1.2),
    "sandstone": Texture(0.085, 0.6, 0.3),
    "limestone_tiles": Texture(0.075, 2.5, 1.3),
    "porcelain": Texture(0.120, 0.8, 1.8),
    "granite": Texture(0.050, 6.0, 1.5),
}
DEFAULT_TEXTURE = Texture(0.05, 2.0, 0.6)


@dataclass(frozen=True)
class Layer:
    name: str
    thickness_m: float
    ccs_pa: float
    mu: float
    founder_doc_m: float | None = None
    texture: Texture | None = None     # None: TEXTURES[name], else DEFAULT_TEXTURE

    def cutting_texture(self) -> Texture:
        """This layer's texture: its own, its material's (by name), or the default."""
        if self.texture is not None:
            return self.texture
        return TEXTURES.get(self.name, DEFAULT_TEXTURE)

    def __post_init__(self) -> None:
        if not self.thickness_m > 0:
            raise ValueError(f"layer {self.name!r}: thickness_m must be > 0")
        if not self.ccs_pa > 0:
            raise ValueError(f"layer {self.name!r}: ccs_pa must be > 0")
        if not 0 < self.mu < 3:
            raise ValueError(f"layer {self.name!r}: mu must be within 0..3")


@dataclass
class RockColumn:
    layers: list[Layer]
    tops: list[float] = field(init=False)

    def __post_init__(self) -> None:
        if not self.layers:
            raise ValueError("rock column has no layers")
        t, self.tops = 0.0, []
        for lay in self.layers:
            self.tops.append(t)
            t += lay.thickness_m
        self.total_m = t

    def index_at(self, depth_m: float) -> int:
        """Layer index at ``depth_m`` below the rock top (clamped to the column)."""
        i = 0
        for k, top in enumerate(self.tops):
            if depth_m >= top:
                i = k
        return i

    def boundaries(self) -> list[float]:
        return self.tops[1:] + [self.total_m]


def thesis_sample() -> RockColumn:
    """The thesis lab sample (fig. 3.12), top to bottom.  Strengths are typical
    values for these materials (the thesis does not list them)."""
    return RockColumn([
        Layer("soft_cement", 7 * IN, 10e6, 0.55),
        Layer("sandstone", 2 * IN, 40e6, 0.65),
        Layer("granular_cement", 2.5 * IN, 15e6, 0.60),
        Layer("limestone_tiles", 1.5 * IN, 50e6, 0.50),
        Layer("asphalt", 4 * IN, 3e6, 0.35, founder_doc_m=0.3e-3),
    ])


LIBRARY = {
    # extra materials for scenarios (thesis fig. 4.10 and harder rock)
    "soft_cement": (10e6, 0.55), "sandstone": (40e6, 0.65), "granular_cement": (15e6, 0.60),
    "limestone_tiles": (50e6, 0.50), "asphalt": (3e6, 0.35), "porcelain": (120e6, 0.30),
    "rubber": (2e6, 0.90), "granite": (150e6, 0.55), "shale": (30e6, 0.60),
}
