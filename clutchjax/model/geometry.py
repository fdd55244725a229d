"""What the disc pack's geometry implies: masses, inertias, capacity, axial force, heat capacity.

A clutch of N friction pairs (``clutch.n_pairs``, even) stacks N/2 friction discs (the driven
side: sintered friction material, ``thermal.density_kg_m3``, thickness H_f =
``thermal.thickness_m``) between N/2 + 1 steel plates (the driving side: a pressure plate, N/2 − 1
separator plates and a reaction plate). Every part is taken as a flat ring over the friction
annulus r1 ≤ r ≤ r2; what lies outside it (hubs, splines, the housing) is the **hub allowance**,
the part of each side's inertia the geometry does not move. It is read off the parameter set a
design starts from, so a design at that set's own geometry returns it unchanged, bit for bit:

    I_c2(design) = I_c2(start) + I_discs(design) − I_discs(start)
    I_c1(design) = I_c1(start) + I_plates(design) − I_plates(start)

    a ring of density ρ, thickness t:  m = ρ·π(r2² − r1²)·t,   I = m·(r1² + r2²)/2

With the default set (r1 = 56.63 mm, r2 = 100 mm, H_f = 17 mm, ρ = 7455 kg/m³, two pairs) the
friction disc is 2.705 kg and 0.01786 kg·m², so the hub allowance of I_c2 = 0.02161 kg·m² is
0.00375 kg·m² (17 %); the two 4 mm steel plates are 0.670 kg and 0.00443 kg·m² each, leaving
0.0411 kg·m² of the estimated I_c1 = 0.05 kg·m² to the engine-side hub.

The torque capacity at the maximum pressure is Eq. 3 at zero slip (Eq. 5: N·u_s·F_n·R), the
axial force F_n = P_max·π(r2² − r1²) the actuator must apply, and the pack's heat capacity that
of the friction discs (the field of §6 is one friction disc).

Everything is a differentiable function of the parameter set (r1, r2, H_f, P_max and the
densities may be traced); N enters as a number. docs/MODEL.md §11.
"""

from __future__ import annotations

import dataclasses
import math

from .friction import capacity_Nm
from .pytree import pytree_dataclass

__all__ = [
    "Plates",
    "ring_mass_kg",
    "ring_inertia_kg_m2",
    "friction_disc_count",
    "steel_plate_count",
    "friction_discs_mass_kg",
    "friction_discs_inertia_kg_m2",
    "steel_plates_mass_kg",
    "steel_plates_inertia_kg_m2",
    "pack_mass_kg",
    "pack_inertia_kg_m2",
    "torque_capacity_Nm",
    "axial_force_N",
    "pack_heat_capacity_J_K",
    "with_geometry",
]


@pytree_dataclass
class Plates:
    """The steel plates of the driving side (not in :class:`clutchjax.Params`: only a design
    moves them).

    Attributes:
        density_kg_m3: steel, 7850 kg/m³ (published: carbon and low-alloy steels, 7850 kg/m³,
            e.g. EN 10025 structural steel).
        thickness_m: each plate, 4 mm (engineering estimate: pressure and separator plates of
            dry multi-plate clutches are 2–6 mm).
    """

    density_kg_m3: float = 7850.0
    thickness_m: float = 0.004


def ring_mass_kg(r1_m, r2_m, thickness_m, density_kg_m3):
    """Mass of a flat ring r1 ≤ r ≤ r2 of the given thickness and density [kg]: ρ·π(r2² − r1²)·t."""
    return density_kg_m3 * math.pi * (r2_m**2 - r1_m**2) * thickness_m


def ring_inertia_kg_m2(r1_m, r2_m, thickness_m, density_kg_m3):
    """Polar moment of inertia of that ring about its axis [kg·m²]: m·(r1² + r2²)/2."""
    return 0.5 * ring_mass_kg(r1_m, r2_m, thickness_m, density_kg_m3) * (r1_m**2 + r2_m**2)


def friction_disc_count(params):
    """N/2 friction discs (each has two friction faces)."""
    return 0.5 * params.clutch.n_pairs


def steel_plate_count(params):
    """N/2 + 1 steel plates: a pressure plate, N/2 − 1 separator plates, a reaction plate."""
    return 0.5 * params.clutch.n_pairs + 1.0


def _disc(params, fn):
    c, th = params.clutch, params.thermal
    return friction_disc_count(params) * fn(c.radius_inner_m, c.radius_outer_m, th.thickness_m, th.density_kg_m3)


def _plates(params, plates, fn):
    c = params.clutch
    return steel_plate_count(params) * fn(c.radius_inner_m, c.radius_outer_m, plates.thickness_m, plates.density_kg_m3)


def friction_discs_mass_kg(params):
    """Mass of the N/2 friction discs over the friction annulus [kg]."""
    return _disc(params, ring_mass_kg)


def friction_discs_inertia_kg_m2(params):
    """Their moment of inertia [kg·m²] (the part of I_c2 the geometry sets)."""
    return _disc(params, ring_inertia_kg_m2)


def steel_plates_mass_kg(params, plates: Plates = Plates()):
    """Mass of the N/2 + 1 steel plates over the friction annulus [kg]."""
    return _plates(params, plates, ring_mass_kg)


def steel_plates_inertia_kg_m2(params, plates: Plates = Plates()):
    """Their moment of inertia [kg·m²] (the part of I_c1 the geometry sets)."""
    return _plates(params, plates, ring_inertia_kg_m2)


def pack_mass_kg(params, plates: Plates = Plates()):
    """The disc pack's mass [kg]: friction discs and steel plates (hubs not included)."""
    return friction_discs_mass_kg(params) + steel_plates_mass_kg(params, plates)


def pack_inertia_kg_m2(params, plates: Plates = Plates()):
    """The disc pack's rotating inertia [kg·m²]: both sides' rings (hubs not included)."""
    return friction_discs_inertia_kg_m2(params) + steel_plates_inertia_kg_m2(params, plates)


def torque_capacity_Nm(params, pressure_Pa=None):
    """Static torque capacity [N·m] at ``pressure_Pa`` (default ``clutch.pressure_max_Pa``):
    N·u_s·P·π(r2² − r1²)·R = (2π/3)·N·u_s·P·(r2³ − r1³), Eq. 3 at zero slip, Eq. 5."""
    p = params.clutch.pressure_max_Pa if pressure_Pa is None else pressure_Pa
    return capacity_Nm(params.clutch, p)


def axial_force_N(params, pressure_Pa=None):
    """Clamp force F_n = P·π(r2² − r1²) [N] at ``pressure_Pa`` (default P_max), Eq. 5."""
    c = params.clutch
    p = c.pressure_max_Pa if pressure_Pa is None else pressure_Pa
    return p * math.pi * (c.radius_outer_m**2 - c.radius_inner_m**2)


def pack_heat_capacity_J_K(params):
    """Heat capacity of the N/2 friction discs [J/K]: m·c (the steel plates, which take the
    share 1 − ``thermal.heat_partition`` of the heat, are not modelled thermally)."""
    return friction_discs_mass_kg(params) * params.thermal.specific_heat_J_kg_K


def with_geometry(params, *, radius_inner_m=None, radius_outer_m=None, thickness_m=None, n_pairs=None, pressure_max_Pa=None, plates: Plates = Plates()):
    """``params`` with the disc pack's geometry replaced (each argument left ``None`` keeps
    its value) and both sides' inertias moved with it, their hub allowances kept:
    I_c2 += ΔI_discs, I_c1 += ΔI_plates (module docstring). Traced values are welcome
    (gradients with respect to r1, r2, H_f, P_max); the result is not validated here."""
    c, th = params.clutch, params.thermal
    new_c = dataclasses.replace(
        c,
        radius_inner_m=c.radius_inner_m if radius_inner_m is None else radius_inner_m,
        radius_outer_m=c.radius_outer_m if radius_outer_m is None else radius_outer_m,
        n_pairs=c.n_pairs if n_pairs is None else n_pairs,
        pressure_max_Pa=c.pressure_max_Pa if pressure_max_Pa is None else pressure_max_Pa,
    )
    new_th = th if thickness_m is None else dataclasses.replace(th, thickness_m=thickness_m)
    moved = dataclasses.replace(params, clutch=new_c, thermal=new_th)
    if all(v is None for v in (radius_inner_m, radius_outer_m, thickness_m, n_pairs)):
        return moved  # the inertias do not depend on P_max
    d_driven = friction_discs_inertia_kg_m2(moved) - friction_discs_inertia_kg_m2(params)
    d_driving = steel_plates_inertia_kg_m2(moved, plates) - steel_plates_inertia_kg_m2(params, plates)
    new_c = dataclasses.replace(new_c, inertia_driven_kg_m2=c.inertia_driven_kg_m2 + d_driven, inertia_driving_kg_m2=c.inertia_driving_kg_m2 + d_driving)
    return dataclasses.replace(moved, clutch=new_c)
