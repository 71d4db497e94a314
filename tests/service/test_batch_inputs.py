"""What a batch job reads: folders, globs, manifests (CSV, JSONL, Parquet), names of its files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pq = pytest.importorskip("pyarrow.parquet")
import pyarrow as pa

from seg2reg.service.batch.inputs import BatchInput, discover_inputs, source_stamp
from seg2reg.service.core.errors import InvalidParameterError


def _touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")
    return path


def test_a_folder_is_searched_recursively_for_images_only(tmp_path: Path) -> None:
    wanted = [_touch(tmp_path / "b.JPG"), _touch(tmp_path / "a" / "deep" / "c.png"), _touch(tmp_path / "z.webp")]
    wanted.append(_touch(tmp_path / "phone" / "p.HEIC"))
    _touch(tmp_path / "notes.txt")
    _touch(tmp_path / "layout.json")
    _touch(tmp_path / "b.overlay.png")  # what `seg2reg predict --overlay` drew beside b.JPG
    found = discover_inputs(str(tmp_path))
    assert [item.uri for item in found] == sorted(str(path.resolve()) for path in wanted)
    assert {item.name for item in found} == {"b", "a/deep/c", "z", "phone/p"}
    assert all(item.overrides == () for item in found)


def test_a_glob_takes_what_it_matches(tmp_path: Path) -> None:
    _touch(tmp_path / "x" / "one.jpg")
    _touch(tmp_path / "y" / "two.jpg")
    _touch(tmp_path / "y" / "two.png")
    found = discover_inputs(str(tmp_path / "**" / "*.jpg"))
    assert [Path(item.uri).name for item in found] == ["one.jpg", "two.jpg"]
    assert [item.name for item in found] == ["x/one", "y/two"]  # relative to their common folder


def test_same_stems_get_distinct_names(tmp_path: Path) -> None:
    _touch(tmp_path / "room.jpg")
    _touch(tmp_path / "room.png")
    names = [item.name for item in discover_inputs(str(tmp_path))]
    assert len(set(names)) == 2 and all(name.startswith("room-") for name in names)


def test_csv_manifest_rows_carry_camera_height_and_options(tmp_path: Path) -> None:
    _touch(tmp_path / "images" / "a.jpg")
    manifest = tmp_path / "list.csv"
    manifest.write_text(
        "path,camera_height,options\n"
        'images/a.jpg,1.4,"{""secondary"": false}"\n'
        "images/a.jpg,,\n"
        'images/a.jpg,1.4,"{""secondary"": false}"\n'  # a repeat of the first row: dropped
    )
    found = discover_inputs(str(manifest))
    assert len(found) == 2
    assert found[0].uri == str((tmp_path / "images" / "a.jpg").resolve())
    assert found[0].overrides == (("camera_height_m", 1.4), ("secondary", False))
    assert found[1].overrides == ()
    assert found[0].input_id != found[1].input_id  # same file, other options: another input
    assert found[0].name != found[1].name


def test_jsonl_and_parquet_manifests_read_alike(tmp_path: Path) -> None:
    rows = [{"uri": str(tmp_path / "a.jpg"), "camera_height": 2.0}, {"uri": "file:///data/b.jpg", "options": None}]
    (tmp_path / "m.jsonl").write_text("\n".join(json.dumps(row) for row in rows) + "\n\n")
    pq.write_table(pa.Table.from_pylist(rows), tmp_path / "m.parquet")
    from_jsonl = discover_inputs(str(tmp_path / "m.jsonl"))
    from_parquet = discover_inputs(str(tmp_path / "m.parquet"))
    assert [(i.uri, i.overrides) for i in from_jsonl] == [(i.uri, i.overrides) for i in from_parquet]
    assert from_jsonl[1].uri == "file:///data/b.jpg"  # URIs are kept as given
    assert from_jsonl[0].overrides == (("camera_height_m", 2.0),)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("name\nx.jpg\n", "a 'path' or 'uri' column"),
        ("path\n\n", "no rows"),
        ('path,options\nx.jpg,"[1, 2]"\n', "must be a JSON object"),
        ("path,options\nx.jpg,{oops\n", "is not JSON"),
        ("path,camera_height\nx.jpg,tall\n", "is not a number"),
        ("path\n\xff\xfe.jpg\n", "not UTF-8 text"),
    ],
)
def test_malformed_manifests_are_refused_with_the_reason(tmp_path: Path, text: str, expected: str) -> None:
    (tmp_path / "m.csv").write_bytes(text.encode("latin-1"))
    with pytest.raises(InvalidParameterError, match=expected):
        discover_inputs(str(tmp_path / "m.csv"))


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("m.jsonl", b'{"path": "\xff.jpg"}\n', "not UTF-8 text"),
        ("m.parquet", b"not parquet", "not a readable Parquet manifest"),
        ("m.jsonl", b'{"path": 5}\n', "'path' must be a path or URI string, got 5"),
        ("m.jsonl", b'{"path": "a.jpg", "camera_height": true}\n', "camera_height True is not a number"),
    ],
)
def test_a_manifest_of_the_wrong_bytes_or_types_is_refused(
    tmp_path: Path, name: str, content: bytes, expected: str
) -> None:
    (tmp_path / name).write_bytes(content)
    with pytest.raises(InvalidParameterError, match=expected):
        discover_inputs(str(tmp_path / name))


def test_a_csv_saved_by_excel_with_a_byte_order_mark_reads_its_path_column(tmp_path: Path) -> None:
    _touch(tmp_path / "a.jpg")
    (tmp_path / "m.csv").write_bytes("path,camera_height\na.jpg,1.5\n".encode("utf-8-sig"))
    (found,) = discover_inputs(str(tmp_path / "m.csv"))
    assert found.uri == str((tmp_path / "a.jpg").resolve()) and found.overrides == (("camera_height_m", 1.5),)


def test_a_row_whose_option_is_a_list_is_kept_for_the_plan_to_refuse(tmp_path: Path) -> None:
    rows = [{"path": "a.jpg", "options": {"simplify_m": [1]}}, {"path": "a.jpg", "options": {"polygon": {"a": 1}}}]
    (tmp_path / "m.jsonl").write_text("\n".join(json.dumps(row) for row in rows * 2))
    found = discover_inputs(str(tmp_path / "m.jsonl"))
    assert [item.overrides for item in found] == [(("simplify_m", [1]),), (("polygon", {"a": 1}),)]


def test_the_jobs_own_output_folder_is_no_input(tmp_path: Path) -> None:
    _touch(tmp_path / "in" / "room.jpg")
    _touch(tmp_path / "in" / "out" / "_files" / "room.overlay.png")
    found = discover_inputs(str(tmp_path / "in"), exclude=tmp_path / "in" / "out")
    assert [item.name for item in found] == ["room"]
    with pytest.raises(InvalidParameterError, match="matches no file"):
        discover_inputs(str(tmp_path / "in" / "**" / "*.png"), exclude=tmp_path / "in" / "out")
    assert len(discover_inputs(str(tmp_path / "in" / "**" / "*.png"))) == 1


def test_nothing_to_read_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(InvalidParameterError, match="no .* images"):
        discover_inputs(str(tmp_path / "empty"))
    with pytest.raises(InvalidParameterError, match="no such file"):
        discover_inputs(str(tmp_path / "missing"))
    with pytest.raises(InvalidParameterError, match="matches no file"):
        discover_inputs(str(tmp_path / "*.jpg"))


def test_file_uris_are_listed_and_stamped_through_fsspec(tmp_path: Path) -> None:
    pytest.importorskip("fsspec")
    image = _touch(tmp_path / "sub" / "a.jpg")
    found = discover_inputs(f"file://{tmp_path}")
    assert [item.uri for item in found] == [f"file://{image}"]
    assert source_stamp(found[0].uri).startswith("1:")  # one byte
    assert source_stamp(str(tmp_path / "gone.jpg")) is None


def test_the_identity_depends_on_location_and_options_only() -> None:
    a = BatchInput("/x/a.jpg", (("secondary", False),), name="a")
    assert a.input_id == BatchInput("/x/a.jpg", (("secondary", False),), name="other").input_id
    assert a.input_id != BatchInput("/x/a.jpg").input_id != BatchInput("/y/a.jpg").input_id
