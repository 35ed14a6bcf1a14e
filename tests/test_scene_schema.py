"""The scene schema is the one declaration of the scene format: docs/scene_format.md's tables are generated from
it (stale docs fail here), the loader accepts exactly its keys, [solver] reuses SolverOptions' declarations, and
declared bounds are read in the loader's wording."""
import dataclasses

import pytest
from scene_cases import TWO_LINK

from flexwarp.errors import InputError
from flexwarp.io import scene_schema as schema
from flexwarp.io.common_fields import T_END
from flexwarp.io.locate import Context, Where
from flexwarp.io.scene_loader import load_scene
from flexwarp.io.schema import Field
from flexwarp.kernels.codes import DRIVE_LABELS, DriveKind
from flexwarp.solver import SOLVER_FIELDS


def test_docs_are_generated_from_the_schema():
    text = schema.DOC_PATH.read_text(encoding="utf-8")
    assert schema.format_markdown(text) == text, "docs/scene_format.md is stale: run python -m flexwarp.io.scene_schema"
    for key in [*schema.DOC_TABLES, *schema.DOC_SNIPPETS]:
        assert f"<!-- generated: {key} -->" in text, f"{key} is not documented"
    assert schema.main(["--check", str(schema.DOC_PATH)]) == 0


def test_stale_docs_are_detected(tmp_path):
    p = tmp_path / "doc.md"
    p.write_text("intro\n<!-- generated: body -->\nold table\n<!-- end generated -->\nmore\n")
    assert schema.main(["--check", str(p)]) == 1
    assert schema.main([str(p)]) == 0 and schema.main(["--check", str(p)]) == 0
    assert "| `inertia` |" in p.read_text() and p.read_text().startswith("intro\n")
    with pytest.raises(KeyError, match="nothing generated"):
        schema.format_markdown("<!-- generated: nope -->\n<!-- end generated -->")


def test_solver_table_reuses_the_solver_options_declarations():
    fields = {f.name: f for f in schema.SOLVER.fields}
    assert [f.name for f in schema.SOLVER.fields if f.name != "t_end"] == [f.name for f in SOLVER_FIELDS]
    for f in SOLVER_FIELDS:
        if f.name == "dt":
            assert dataclasses.replace(fields["dt"], default=f.default, doc=f.doc) == f
        else:
            assert fields[f.name] is f
    assert dataclasses.replace(fields["t_end"], default=T_END.default, doc=T_END.doc) == T_END
    assert tuple(d.label for d in schema.DRIVES) == DRIVE_LABELS


TABLE_OF = [  # (table, TOML snippet that adds a bad key to it, Where text)
    (schema.SCENE, ('[scene]\n', '[scene]\nbogus = 1\n'), "scene.bogus"),
    (schema.BEAM, ('name = "link1"\nstart', 'name = "link1"\nbogus = 1\nstart'), "beam[0].bogus"),
    (schema.JOINT, ('name = "joint2"\n', 'name = "joint2"\nbogus = 1\n'), "joint[1].bogus"),
    (schema.RECORD, ('[record]\n', '[record]\nbogus = 1\n'), "record.bogus"),
    (schema.SOLVER, ('[solver]\n', '[solver]\nbogus = 1\n'), "solver.bogus"),
    (schema.SECTIONS["tube"], ('d_inner = 0.027', 'd_inner = 0.027\nbogus = 1'), "sections.tube30.bogus"),
    (schema.DRIVES[DriveKind.REST_TO_REST], ('duration = 6.283185307179586 }', 'duration = 1.0, bogus = 1 }'),
     "joint[0].drive.bogus"),
]


@pytest.mark.parametrize("table,change,where", TABLE_OF, ids=[t[2] for t in TABLE_OF])
def test_loader_accepts_exactly_the_declared_keys(table, change, where):
    assert change[0] in TWO_LINK
    with pytest.raises(InputError) as e:
        load_scene(TWO_LINK.replace(*change, 1))
    assert f"{where}: unknown key 'bogus'" in str(e.value)
    assert str(e.value).endswith(f"expected one of: {', '.join(table.keys)}")


def test_body_mass_load_and_initial_keys_are_the_declared_ones():
    text = TWO_LINK + ('\n[[mass]]\nat = "link2.end"\nmass = 0.5\nbogus = 1\n')
    with pytest.raises(InputError, match=f"expected one of: {', '.join(schema.MASS.keys)}$"):
        load_scene(text)
    for table, key in ((schema.LOAD, "load"), (schema.BODY, "body")):
        with pytest.raises(InputError, match=f"{key}\\[0\\].bogus.*expected one of: {', '.join(table.keys)}$"):
            load_scene(TWO_LINK + f'\n[[{key}]]\nbogus = 1\n')


@pytest.mark.parametrize("field,value,expect", [
    (Field("x", "float", "s", low=0.0, low_open=True, high=10.0), -1.0, "a positive number [s]"),
    (Field("x", "float", "s", low=0.0, low_open=True, high=10.0), 11.0, "a number in (0, 10] [s]"),
    (Field("x", "float", "-", low=0.0), -1.0, "a number >= 0"),
    (Field("x", "float", "-", low=0.0, high=1.0), 2.0, "a number in [0, 1]"),
    (Field("x", "float", "-", low=-1.0, high=0.5, low_open=True, high_open=True), 0.5, "a number in (-1, 0.5)"),
    (Field("x", "float", "m", high=3.0), 4.0, "a number <= 3 [m]"),
    (Field("x", "float", "m", low=2.0), 1.0, "a number >= 2 [m]"),
    (Field("x", "float", "m"), float("nan"), "a finite number [m]"),
    (Field("x", "float", "m"), True, "a number [m]"),
    (Field("x", "int", low=1, high=5), 6, "an integer in 1..5"),
    (Field("x", "int", low=1), 0, "an integer >= 1"),
    (Field("x", "direction"), [0, 0, 0], "a non-zero 3-vector"),
])
def test_declared_bounds_are_read_in_the_loader_wording(field, value, expect):
    with pytest.raises(InputError) as e:
        field.read(Context("f.toml"), Where("t") / "x", value)
    assert str(e.value).startswith(f"f.toml: t.x: expected {expect}, got ")


def test_table_read_fills_defaults_and_refuses_missing_required_keys():
    ctx, w = Context("f.toml"), Where("body", 0)
    f = schema.BODY.read(ctx, w, {"name": "b", "mass": 1.0, "inertia": [1, 1, 1]})
    assert f["free"] is False and f["position"].tolist() == [0, 0, 0] and "rotation" not in f
    with pytest.raises(InputError, match=r"^f\.toml: body\[0\]: missing required key 'inertia' "
                                         r"\(3 principal moments or a symmetric 3x3 matrix \[kg m\^2\]\)$"):
        schema.BODY.read(ctx, w, {"name": "b", "mass": 1.0})
