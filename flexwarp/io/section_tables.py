"""Materials and beam sections from scene-file values (named, or inline tables); scene beams and URDF links made
flexible both read them here."""
from __future__ import annotations

import difflib

from flexwarp.io.locate import Where
from flexwarp.io.scene_schema import MATERIAL, SECTION_TYPE, SECTIONS
from flexwarp.sections import MATERIALS, Material, Section


def parse_material(ctx, where, v, named=None) -> Material:
    """A material name (MATERIALS or [materials.NAME]) or a table {E [Pa], nu [-], rho [kg/m^3], G [Pa]}."""
    named = named or {}
    if isinstance(v, str):
        if v in named:
            return parse_material(ctx, Where(f"materials.{v}"), named[v], None)
        if v in MATERIALS:
            return MATERIALS[v]
        choices = sorted(set(MATERIALS) | set(named))
        close = difflib.get_close_matches(v, choices, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ctx.expected(where, f"a material name from {choices} or a table {{E, nu, rho}}{hint}", v)
    if not isinstance(v, dict):
        raise ctx.expected(where, "a material name or a table {E, nu, rho}", v)
    f = MATERIAL.read(ctx, where, v)
    return ctx.wrap(where, Material, f["E"], f["nu"], f["rho"], f.get("G"))


def parse_section(ctx, where, v, nu, named=None) -> Section:
    """A section name ([sections.NAME]) or a table {type = tube | circle | rectangle | user, ...} [m]."""
    named = named or {}
    if isinstance(v, str):
        if v in named:
            return parse_section(ctx, Where(f"sections.{v}"), named[v], nu, None)
        if not named:
            raise ctx.expected(where, "a section table {type = \"tube\" | \"circle\" | \"rectangle\" | \"user\", ...} "
                                      "(no [sections.NAME] tables are defined)", v)
        close = difflib.get_close_matches(v, list(named), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ctx.expected(where, f"a section table or the name of a [sections.NAME] table {sorted(named)}{hint}", v)
    if not isinstance(v, dict):
        raise ctx.expected(where, "a section table {type = \"tube\", d_outer, d_inner} or a section name", v)
    if "type" not in v:
        raise ctx.fail(where, f"missing required key 'type' ({SECTION_TYPE.expected()})")
    kind = SECTION_TYPE.read(ctx, where / "type", v["type"])
    f = SECTIONS[kind].read(ctx, where, v)
    if kind == "user":
        return ctx.wrap(where, Section.user, f["stiffness"], f["mass"])
    if kind == "tube":
        if f["d_inner"] >= f["d_outer"]:
            raise ctx.expected(where / "d_inner", f"d_inner < d_outer = {v['d_outer']!r} [m]", v["d_inner"])
        return ctx.wrap(where, Section.tube, f["d_outer"], f["d_inner"], nu)
    if kind == "circle":
        return ctx.wrap(where, Section.circle, f["d"], nu)
    return ctx.wrap(where, Section.rectangle, f["width"], f["height"], nu)


def _is_user_section(v, named) -> bool:
    if isinstance(v, str) and isinstance(named.get(v), dict):
        v = named[v]
    return isinstance(v, dict) and v.get("type") == "user"


def parse_section_material(ctx, where, item, named_sections, named_materials):
    """(Section, Material | None) of a beam-like table with keys section and material (a user section needs no
    material; a geometric one takes its Poisson's ratio from the material)."""
    if "section" not in item:
        raise ctx.fail(where, "missing required key 'section'")
    sec_v = item["section"]
    mat = None
    if "material" in item:
        mat = parse_material(ctx, where / "material", item["material"], named_materials)
    elif not _is_user_section(sec_v, named_sections):
        raise ctx.fail(where, "missing required key 'material' (a name from "
                              f"{sorted(MATERIALS)} or a table {{E, nu, rho}})")
    sec = parse_section(ctx, where / "section", sec_v, mat.nu if mat is not None else 0.3, named_sections)
    return sec, mat
