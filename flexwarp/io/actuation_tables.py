"""The readers of the scene-file actuation tables (issue 13): [[tendon]] (with its helix table) and [[rest_strain]].
Each reads its declared fields (flexwarp.io.scene_schema: TENDON, TENDON_HELIX, REST_STRAIN), checks what the
declarations cannot (eyelets inside the section, a termination on the same beam after the start), and adds to the
builder of a SceneContext; the initial tensions and inputs reach the State at finalize."""
from __future__ import annotations

import numpy as np

from flexwarp import actuation
from flexwarp.io import readers
from flexwarp.io import scene_schema as schema
from flexwarp.io.drive_tables import read_declared_coordinates
from flexwarp.io.locate import Where


def _beam(sc, where, ref):
    """The Beam a `beam` field names."""
    target = sc.node(where, ref, allow_beam=True)
    if not hasattr(target, "nodes"):
        raise sc.ctx.expected(where, "the name of a [[beam]] (not a body or a beam node)", ref)
    return target


def _pair(sc, where, v):
    if not (isinstance(v, list) and len(v) == 2 and all(readers.is_number(x) for x in v)):
        raise sc.ctx.expected(where, "a list of 2 numbers (y, z) [m]", v)
    return [float(x) for x in v]


def _run_end(sc, w, it, beam):
    """Node list of the tendon's run (start to end)."""
    if "end" not in it:
        return beam.nodes
    end = sc.node(w / "end", it["end"])
    if end == beam.first:
        raise sc.ctx.expected(w / "end", f"a node of beam {beam.name!r} after its start (a tendon cannot end where "
                                         "it starts)", it["end"])
    if end not in beam.nodes:
        raise sc.ctx.expected(w / "end", f"a node of beam {beam.name!r} (the tendon's own beam)", it["end"])
    return beam.nodes[: beam.nodes.index(end) + 1]


def _route(sc, w, it, beam, nodes):
    """(y, z) of every eyelet from offset, offsets or helix (exactly one)."""
    given = [k for k in ("offset", "offsets", "helix") if k in it]
    if len(given) != 1:
        raise sc.ctx.fail(w, "give exactly one of 'offset' (y, z), 'offsets' (one (y, z) per node) and 'helix' "
                             f"{{radius, turns, phase}}; got {given or 'none'}")
    if "offset" in it:
        return np.array([_pair(sc, w / "offset", it["offset"])] * len(nodes)), "offset"
    if "offsets" in it:
        v = it["offsets"]
        if not (isinstance(v, list) and len(v) == len(nodes)):
            raise sc.ctx.expected(w / "offsets", f"a list of {len(nodes)} (y, z) pairs (one per node of the run on "
                                                 f"beam {beam.name!r})", v)
        return np.array([_pair(sc, w / "offsets" / i, x) for i, x in enumerate(v)]), "offsets"
    h = schema.TENDON_HELIX.read(sc.ctx, w / "helix", it["helix"])
    end = nodes[-1] if "end" in it else None
    offs = sc.ctx.wrap(w / "helix", actuation.helical_offsets, sc.b, beam, h["radius"], h["turns"], h["phase"], end)
    return offs, "helix"


def _read_tendon(sc, i, it, names):
    ctx, w = sc.ctx, Where("tendon", i)
    f = schema.TENDON.read(ctx, w, it)
    name = f.get("name", f"tendon{len(sc.b.tendons)}")
    if name in names:
        raise ctx.fail(w / "name", f"duplicate tendon name {name!r}")
    names.add(name)
    beam = _beam(sc, w / "beam", f["beam"])
    nodes = _run_end(sc, w, it, beam)
    offs, key = _route(sc, w, it, beam, nodes)
    outline = actuation.section_outline(beam.section)
    for k, (y, z) in enumerate(offs):
        why = actuation.eyelet_outside(outline, y, z)
        if why:
            at, value = (w / key / k, it[key][k]) if key == "offsets" else (w / key, it[key])
            raise ctx.expected(at, f"an eyelet inside the section of beam {beam.name!r} (node {k} of the run: {why})",
                               value)
    end = nodes[-1] if "end" in it else None
    ctx.wrap(w, sc.b.add_tendon, beam, offsets=offs, end=end, tension=f["tension"], name=name)


def read_tendons(sc):
    names = {t.name for t in sc.b.tendons}
    for i, it in enumerate(readers.read_array_of_tables(sc.ctx, sc.data, "tendon")):
        _read_tendon(sc, i, it, names)


def _components(sc, w, v):
    if v == "all":
        return actuation.STRAIN_COMPONENTS
    ok = isinstance(v, list) and v and all(isinstance(c, str) and c in actuation.STRAIN_COMPONENTS for c in v)
    if not ok or len(set(v)) != len(v):
        raise sc.ctx.expected(w, f'"all" or a list of distinct names from {list(actuation.STRAIN_COMPONENTS)}', v)
    return tuple(v)


def _read_rest_strain(sc, i, it):
    ctx, w = sc.ctx, Where("rest_strain", i)
    f = schema.REST_STRAIN.read(ctx, w, it)
    beam = _beam(sc, w / "beam", f["beam"])
    comps = _components(sc, w / "components", f["components"])
    elems = None
    if "elements" in f:
        v, ne = f["elements"], len(beam.elements)
        good = isinstance(v, list) and v and all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k < ne
                                                 for k in v) and len(set(v)) == len(v)
        if not good:
            raise ctx.expected(w / "elements", f"a list of distinct element numbers 0..{ne - 1} of beam "
                                               f"{beam.name!r}", v)
        elems = v
    n_in = len(comps) * (len(elems or beam.elements) if f["per_element"] else 1)
    init = read_declared_coordinates(ctx, w / "initial", it.get("initial", 0.0), n_in, schema.REST_STRAIN["initial"])
    ctx.wrap(w, sc.b.add_rest_strain, beam, comps, elems, f["per_element"], init, f.get("name"))


def read_rest_strains(sc):
    for i, it in enumerate(readers.read_array_of_tables(sc.ctx, sc.data, "rest_strain")):
        _read_rest_strain(sc, i, it)
