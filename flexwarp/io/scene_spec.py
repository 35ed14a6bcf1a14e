"""What a scene file loads into: the builder's scene_info (names -> nodes), the record and solver specs, and the
SceneContext that the table readers share while loading (name registry and node references)."""
from __future__ import annotations

import dataclasses
import difflib
import re
from dataclasses import dataclass, field

from flexwarp.solver import SolverOptions


@dataclass
class SceneInfo:
    """What load_scene learned besides the builder (kept on the builder as `scene_info`)."""

    name: str = "scene"
    refs: dict = field(default_factory=dict)  # name -> ("body", node) | ("beam", Beam) | ("node", node) | ("ground",)
    joint_where: list = field(default_factory=list)  # per builder joint: a label for messages
    source: str = "<scene>"


@dataclass
class RecordSpec:
    """Frames recorded by run_scene: names (as in the file), node indices, and the recording interval in steps."""

    frames: list
    nodes: list
    every: int = 1


@dataclass
class SolverSpec:
    """The [solver] table: SolverOptions and the end time t_end [s]."""

    options: SolverOptions
    t_end: float = 1.0

    @property
    def dt(self) -> float:
        return self.options.dt

    def settings(self) -> dict:
        """Every setting as plain values (what a checkpoint stores)."""
        return {**dataclasses.asdict(self.options), "t_end": self.t_end}

    def replace(self, **changes) -> SolverSpec:
        """A copy with some settings changed (t_end or SolverOptions fields)."""
        t_end = changes.pop("t_end", self.t_end)
        return SolverSpec(dataclasses.replace(self.options, **changes), t_end)


_NODE_PART = re.compile(r"node(\d+)")


class SceneContext:
    """State shared by the table readers of one load: the message context, the parsed TOML data, the builder, the
    names defined so far (refs) and the nodes attached by joints and elements."""

    def __init__(self, ctx, data, builder, info: SceneInfo, base_dir):
        self.ctx, self.data, self.b, self.info, self.base_dir = ctx, data, builder, info, base_dir
        self.refs = info.refs
        self.refs["ground"] = ("ground",)
        self.owner_where = {}  # name -> Where of its defining table
        self.attached = set()  # nodes touched by a joint or an element
        self.free_nodes = set()  # nodes of bodies with free = true
        self.sections: dict = {}
        self.materials: dict = {}

    def define(self, where, name, ref):
        """Registers a body, beam or URDF link name (one namespace)."""
        if name in self.refs:
            prev = self.owner_where.get(name)
            raise self.ctx.fail(where / "name", f"duplicate name {name!r} (already used by {prev}); names must be "
                                                "unique")
        self.refs[name] = ref
        self.owner_where[name] = where

    def _unknown(self, where, ref, base_name, allow_ground):
        choices = [k for k in self.refs if allow_ground or k != "ground"]
        close = difflib.get_close_matches(base_name, choices, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        beams = self.data.get("beam", [])
        later = isinstance(beams, list) and any(isinstance(x, dict) and x.get("name") == base_name for x in beams)
        why = " (it is a beam defined later in the file: define it first)" if later else ""
        return self.ctx.expected(where, f"the name of a defined body or beam{why}; known: {', '.join(choices)}{hint}",
                                 ref)

    def node(self, where, ref, allow_ground=False, allow_beam=False):
        """Node index of a reference: "body", "beam.start", "beam.end", "beam.node<k>", a URDF link, or "ground"
        (None; only if allow_ground); a whole beam (its Beam) if allow_beam."""
        ctx = self.ctx
        if not isinstance(ref, str):
            raise ctx.expected(where, "a name (body, 'beam.start', 'beam.end', 'beam.node<k>'"
                                      + (" or 'ground'" if allow_ground else "") + ")", ref)
        base_name, _, part = ref.partition(".")
        r = self.refs.get(base_name)
        if r is None:
            raise self._unknown(where, ref, base_name, allow_ground)
        if r[0] == "ground":
            if part or not allow_ground:
                raise ctx.expected(where, "a body or beam node ('ground' is allowed only as a joint parent)", ref)
            return None
        if r[0] in ("body", "node"):
            if part:
                raise ctx.expected(where, f"{base_name!r} alone ({base_name!r} is a body: it has a single node)", ref)
            return r[1]
        beam = r[1]
        if not part:
            if allow_beam:
                return beam
            raise ctx.expected(where, f"a node of beam {base_name!r}: '{base_name}.start', '{base_name}.end' or "
                                      f"'{base_name}.node<k>' (k = 0..{len(beam.nodes) - 1})", ref)
        if part == "start":
            return beam.first
        if part == "end":
            return beam.last
        m = _NODE_PART.fullmatch(part)
        if m and int(m.group(1)) < len(beam.nodes):
            return beam.nodes[int(m.group(1))]
        raise ctx.expected(where, f"'{base_name}.start', '{base_name}.end' or '{base_name}.node<k>' with "
                                  f"k = 0..{len(beam.nodes) - 1}", ref)
