"""The GLB mesh: a valid glTF 2.0 binary whose floor, ceiling and walls are the layout, textured by projection."""

from __future__ import annotations

import io
import json
import struct
import sys

import cv2
import numpy as np
import pytest
import shapely

from seg2reg.service.core.errors import MissingDependencyError, Seg2RegError
from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs import mesh

trimesh = pytest.importorskip("trimesh", reason="the mesh extra (trimesh) is not installed")
pytest.importorskip("PIL", reason="the mesh extra (Pillow) is not installed")

# Non-convex, a corner hidden from the camera, and the wall y = −1.2 crosses the seam (x = 0, y < 0).
ROOM = orient_counterclockwise(np.array([[-1.5, -1.2], [1.5, -1.2], [1.5, 1.0], [3.0, 2.5], [-1.5, 2.5]]))
CAMERA_HEIGHT, LAYOUT_HEIGHT = 1.5, 2.7
COMPONENT_TYPES = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}


def make_layout(polygon: np.ndarray = ROOM) -> Layout:
    return Layout(polygon, LAYOUT_HEIGHT, CAMERA_HEIGHT, polygon, polygon, np.zeros((0, 2)), "ceiling", 1.0)


def panorama(height: int = 128) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (height, 2 * height, 3), dtype=np.uint8)


@pytest.fixture(scope="module")
def glb() -> bytes:
    return mesh.layout_mesh_glb(make_layout(), panorama())


def read_glb(data: bytes) -> tuple[dict, bytes]:
    """The JSON tree and the BIN chunk of a GLB, checking the container (glTF 2.0 §4.4)."""
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    json_length, json_type = struct.unpack_from("<II", data, 12)
    assert json_type == 0x4E4F534A
    tree = json.loads(data[20 : 20 + json_length])
    bin_length, bin_type = struct.unpack_from("<II", data, 20 + json_length)
    assert bin_type == 0x004E4942
    start = 28 + json_length
    return tree, data[start : start + bin_length]


def accessor(tree: dict, binary: bytes, index: int) -> np.ndarray:
    spec = tree["accessors"][index]
    view = tree["bufferViews"][spec["bufferView"]]
    width = COMPONENTS[spec["type"]]
    offset = view.get("byteOffset", 0) + spec.get("byteOffset", 0)
    values = np.frombuffer(binary, COMPONENT_TYPES[spec["componentType"]], spec["count"] * width, offset)
    return values.reshape(spec["count"], width) if width > 1 else values


def primitives(data: bytes) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per mesh name: positions (V, 3), texture coordinates (V, 2) and faces (T, 3), as stored."""
    tree, binary = read_glb(data)
    result = {}
    for node in tree["nodes"]:
        (primitive,) = tree["meshes"][node["mesh"]]["primitives"]
        attributes = primitive["attributes"]
        positions = accessor(tree, binary, attributes["POSITION"]).astype(np.float64)
        st = accessor(tree, binary, attributes["TEXCOORD_0"]).astype(np.float64)
        faces = accessor(tree, binary, primitive["indices"]).reshape(-1, 3)
        result[node["name"]] = (positions, st, faces)
    return result


def test_the_file_is_glb_with_an_unlit_textured_material(glb: bytes) -> None:
    tree, binary = read_glb(glb)
    assert tree["asset"]["version"] == "2.0"
    assert sorted(node["name"] for node in tree["nodes"]) == ["ceiling", "floor", "walls"]
    (material,) = tree["materials"]
    assert "KHR_materials_unlit" in material["extensions"] and "KHR_materials_unlit" in tree["extensionsUsed"]
    (image,) = tree["images"]
    view = tree["bufferViews"][image["bufferView"]]
    jpeg = binary[view.get("byteOffset", 0) : view.get("byteOffset", 0) + view["byteLength"]]
    texture = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert image["mimeType"] == "image/jpeg" and texture.shape == (128, 256, 3)
    assert tree["samplers"][0]["wrapS"] == 10497  # repeat across the seam


def test_surfaces_are_the_layout_in_gltf_axes(glb: bytes) -> None:
    parts = primitives(glb)
    floor, ceiling, walls = parts["floor"][0], parts["ceiling"][0], parts["walls"][0]
    np.testing.assert_allclose(floor[:, 1], -CAMERA_HEIGHT, atol=1e-6)
    np.testing.assert_allclose(ceiling[:, 1], LAYOUT_HEIGHT - CAMERA_HEIGHT, atol=1e-6)
    assert walls[:, 1].min() == pytest.approx(-CAMERA_HEIGHT) and walls[:, 1].max() == pytest.approx(1.2)
    room = shapely.Polygon(ROOM)
    for positions, _, faces in (parts["floor"], parts["ceiling"]):
        footprint = positions[:, [0, 2]] * [1, -1]  # (X, −Z) is the paper frame's (x, y)
        union = shapely.union_all(shapely.polygons(footprint[faces]))
        assert union.symmetric_difference(room).area < 1e-6
    on_walls = shapely.distance(room.exterior, shapely.points(walls[:, 0], -walls[:, 2]))
    assert on_walls.max() < 1e-5


def test_faces_look_into_the_room(glb: bytes) -> None:
    room = shapely.Polygon(ROOM)
    expected = {"floor": [0, 1, 0], "ceiling": [0, -1, 0]}
    for name, (positions, _, faces) in primitives(glb).items():
        corners = positions[faces]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        if name in expected:
            np.testing.assert_allclose(normals, np.broadcast_to(expected[name], normals.shape), atol=1e-6)
        else:
            ahead = corners.mean(axis=1) + 0.01 * normals
            assert shapely.contains_xy(room, ahead[:, 0], -ahead[:, 2]).all()
            np.testing.assert_allclose(normals[:, 1], 0, atol=1e-6)


def expected_st(positions: np.ndarray) -> np.ndarray:
    x, y, z = positions[:, 0], -positions[:, 2], -positions[:, 1]
    u, v = np.arctan2(x, y), np.arctan2(z, np.hypot(x, y))
    return np.stack([u / (2 * np.pi) + 0.5, v / np.pi + 0.5], axis=1)


def test_texture_coordinates_are_where_the_camera_sees_each_vertex(glb: bytes) -> None:
    for name, (positions, st, faces) in primitives(glb).items():
        x, y = positions[:, 0], -positions[:, 2]
        regular = (np.hypot(x, y) > 1e-6) & ~((np.abs(x) < 1e-6) & (y < 0))
        np.testing.assert_allclose(st[regular], expected_st(positions[regular]), atol=1e-6, err_msg=name)
        # No face crosses the seam: each stays on one side of u = ±π.
        assert (np.ptp(st[faces][..., 0], axis=1) < 0.3).all(), name
    # Not mirrored: ahead of the camera (−Z) is the centre column, to its right (+X) column 3W/4.
    positions, st, _ = primitives(glb)["walls"]
    ahead = np.argmin(np.abs(positions[:, 0]) + 10 * (positions[:, 2] > 0))
    right = np.argmin(np.abs(positions[:, 2]) + 10 * (positions[:, 0] < 0))
    assert st[ahead, 0] == pytest.approx(0.5, abs=0.01) and st[right, 0] == pytest.approx(0.75, abs=0.01)


def test_linear_texture_interpolation_stays_close_to_the_projection(glb: bytes) -> None:
    """Random points of the faces, 1 m and more from the camera's vertical: < 2 px error at 1024 columns."""
    rng = np.random.default_rng(1)
    for name, (positions, st, faces) in primitives(glb).items():
        weights = rng.dirichlet([1, 1, 1], size=len(faces))
        points = np.einsum("tk,tkd->td", weights, positions[faces])
        interpolated = np.einsum("tk,tkd->td", weights, st[faces])
        away = np.hypot(points[:, 0], points[:, 2]) > 1.0
        error = np.abs(interpolated - expected_st(points))[away] * [1024, 512]
        assert error.max() < 2.0, name


def test_trimesh_reads_it_back(glb: bytes) -> None:
    scene = trimesh.load(io.BytesIO(glb), file_type="glb", process=False)
    assert sorted(scene.geometry) == ["ceiling", "floor", "walls"]
    floor = scene.geometry["floor"]
    assert floor.area == pytest.approx(shapely.Polygon(ROOM).area, rel=1e-6)
    assert scene.geometry["walls"].area == pytest.approx(shapely.Polygon(ROOM).length * LAYOUT_HEIGHT, rel=1e-6)


def test_a_wide_panorama_is_downscaled_for_the_texture() -> None:
    data = mesh.layout_mesh_glb(make_layout(), panorama(64), max_texture_width=64)
    tree, binary = read_glb(data)
    view = tree["bufferViews"][tree["images"][0]["bufferView"]]
    jpeg = binary[view.get("byteOffset", 0) : view.get("byteOffset", 0) + view["byteLength"]]
    assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR).shape == (32, 64, 3)


def test_without_trimesh_the_error_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "trimesh", None)
    with pytest.raises(MissingDependencyError, match=r'pip install "seg2reg\[mesh\]"'):
        mesh.check_mesh_support()
    with pytest.raises(Seg2RegError, match="trimesh"):
        mesh.layout_mesh_glb(make_layout(), panorama(64))
