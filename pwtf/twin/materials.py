"""Densities for mass = volume x density: what the user says an object is made of.

A scan gives an object's shape, not its weight. Every twin (reconstructed or exported from ground
truth) takes its mass from a volume of the object's geometry times a density, the same way in
both (:func:`estimated_mass`), and the density is **user-supplied** per object, in the scene's
objects config (conf/objects/<scene>.yaml), either as a material name from :data:`MATERIALS` or as
a number::

    twin:
      build:                    # the reconstructed twin
        materials: {sponge: foam}
        densities: {cup: 450}   # kg/m^3, wins over materials
      gt:                       # the ground-truth twin, same keys
        materials: {sponge: foam}

Objects the user says nothing about get the config's ``density`` (900 kg/m^3, plastic-like).

Which volume: the object's **solid**, the volume its seen surface closes (the reconstruction's
ray-parity solid; for the ground-truth twin, its visual meshes' solid: what a perfect scan
sees, not the simplification a synthetic asset collides with, e.g. a drum stick's convex hull).
Except for the materials in :data:`BY_ENCLOSED_VOLUME`, whose densities are over the volume the
object *encloses* (its solid's convex hull, a cup's cavity included): a scan sees into a cup's
cavity or not depending on the views (the walls alone are a fifth of a cup's hull), the hull is
the same either way. A number in ``densities`` is over the solid.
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

BY_ENCLOSED_VOLUME: frozenset[str] = frozenset({"hollow_container", "cardboard_box"})
"""Materials whose density is over the object's enclosed volume (its convex hull), not its solid."""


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


def estimated_mass(
    name: str,
    solid_volume: float,
    hull_volume: float,
    default: float,
    materials: dict[str, str],
    densities: dict[str, float],
    min_mass: float,
) -> float:
    """kg: the object's volume (m^3; its ``hull_volume`` for a :data:`BY_ENCLOSED_VOLUME` material,
    else its ``solid_volume``) x its density (:func:`density_of`), at least ``min_mass``.
    ValueError as :func:`density_of`."""
    density, source = density_of(name, default, materials, densities)
    enclosed = source != "densities" and materials.get(name) in BY_ENCLOSED_VOLUME
    return max(min_mass, (hull_volume if enclosed else solid_volume) * density)


def validate(materials: dict[str, str], densities: dict[str, float]) -> None:
    for name in set(materials) | set(densities):
        density_of(name, 1.0, materials, densities)
