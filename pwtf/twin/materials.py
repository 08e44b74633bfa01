"""Densities for mass = volume x density: what the user says an object is made of.

A scan gives an object's shape, not its weight. Every twin (reconstructed or exported from ground
truth) takes its mass from the enclosed volume of the object's closed mesh times a density, and
the density is **user-supplied** per object, in the scene's objects config
(conf/objects/<scene>.yaml), either as a material name from :data:`MATERIALS` or as a number::

    twin:
      build:                    # the reconstructed twin
        materials: {sponge: foam}
        densities: {cup: 450}   # kg/m^3, wins over materials
      gt:                       # the ground-truth twin, same keys
        materials: {sponge: foam}

Objects the user says nothing about get the config's ``density`` (900 kg/m^3, plastic-like).
The values are *bulk* densities over the volume the mesh encloses (a cup's cavity included: a
hollow thing weighs less per enclosed litre than its material), so ``hollow_*`` entries exist.
"""

from __future__ import annotations

MATERIALS: dict[str, float] = {
    "foam": 200.0,  # kitchen sponge, packing foam
    "wood": 500.0,  # pine / light hardwood (a drum stick)
    "plastic": 900.0,  # solid plastic parts (the default guess)
    "vegetable": 950.0,  # cucumber, apple (just under water)
    "rubber": 1100.0,
    "soil": 1100.0,  # a pot of moist potting soil
    "electronics": 1700.0,  # plastic casing round copper and ferrite (a phone charger)
    "ceramic": 2300.0,
    "hollow_container": 450.0,  # a thin-walled cup or box, by its enclosed volume
    "cardboard_box": 150.0,  # an empty cardboard box, by its enclosed volume
}
"""Material name -> bulk density, kg/m^3 (handbook values for the material, rounded)."""


def density_of(name: str, default: float, materials: dict[str, str], densities: dict[str, float]):
    """(density kg/m^3, where it came from) for the object ``name``.

    ``densities[name]`` wins, then ``MATERIALS[materials[name]]``, else ``default``. An unknown
    material name raises ValueError naming the known ones."""
    if name in densities:
        d = float(densities[name])
        if d <= 0:
            raise ValueError(f"density of '{name}' must be positive, got {d}")
        return d, "densities"
    if name in materials:
        m = str(materials[name])
        if m not in MATERIALS:
            raise ValueError(f"unknown material {m!r} for '{name}' (known: {', '.join(sorted(MATERIALS))})")
        return MATERIALS[m], f"material {m}"
    return float(default), "default"


def validate(materials: dict[str, str], densities: dict[str, float]) -> None:
    for name in set(materials) | set(densities):
        density_of(name, 1.0, materials, densities)
