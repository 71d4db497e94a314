"""The GLB mesh: floor, ceiling and walls of the room, textured with its panorama (glTF 2.0 binary).

Frame: glTF's — metres, right-handed, +Y up; the camera sits at the origin and looks along −Z
at the panorama's centre column (the usual OpenGL camera). From the paper frame
(``seg2reg.service.core.geometry.equirect``: x right, y forward, z down, a left-handed frame
with up = −z) the map is::

    X = x,   Y = −z,   Z = −y          (and back: x = X, y = −Z, z = −Y)

a change of handedness (determinant −1) that keeps the room unmirrored: right stays right,
forward becomes −Z, up becomes +Y. So the floor is the plane Y = −camera_height, the
ceiling Y = layout_height − camera_height, and the floor's footprint (X, −Z) is the
layout's polygon.

Texture: the panorama itself (downscaled to ``max_texture_width`` if wider, JPEG). Each
vertex's texture coordinate is where the camera sees it: (u, v) = equirect angles of its
paper-frame point, s = u / 2π + 0.5, t = v / π + 0.5 (glTF's texture origin is the image's
top-left, so t = 0 is the top row), which is pixel column s·W − 0.5, row t·H − 0.5 of the
image, the paper's pixel-centre convention. Because s and t are interpolated linearly
inside a triangle while the projection is not, the surfaces are cut finely: walls every
``max_angle_deg`` of azimuth and of elevation, floor and ceiling on a square grid of
``grid_m``. Faces never cross the seam u = ±π (the half-line x = 0, y < 0): the grid has a
line on x = 0 and walls are split where they cross it, and a vertex on the seam takes
s = 0 or 1 from the side of its face. The vertex below (and above) the camera, where u is
undefined, takes its face's mean s. The material is unlit (``KHR_materials_unlit``), since
the texture is a photograph; faces are one-sided and face the room's inside, so a viewer
outside sees in through the near walls ("doll's house").

Library: ``trimesh`` (MIT, maintained, numpy-only core) writes the glTF: buffers, accessors,
the embedded image, the material; ``Pillow`` holds the texture image for it. Both are the
``mesh`` extra, imported only when a mesh is made. (``pygltflib`` would only wrap the JSON;
writing GLB by hand would re-implement what trimesh maintains and tests.) The floor is
triangulated with shapely's constrained Delaunay triangulation (GEOS, any simple polygon,
non-convex included).
"""

from __future__ import annotations

import io
from typing import Any, Optional

import cv2
import numpy as np
import shapely
from numpy.typing import NDArray

from seg2reg.service.core.errors import MissingDependencyError, Seg2RegError
from seg2reg.service.core.geometry.rectify import rectify_panorama
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs._common import check_panorama
from seg2reg.service.outputs.record import OutputFormat

INSTALL_HINT = 'pip install "seg2reg[mesh]"'
DEFAULT_MAX_ANGLE_DEG = 3.0
"""Largest azimuth and elevation step of a wall face, degrees."""

DEFAULT_MAX_TEXTURE_WIDTH = 4096
"""Wider panoramas are downscaled for the texture: WebGL viewers commonly cap textures at 4096 px."""

_MAX_GRID_CELLS = 8_000
_JPEG_QUALITY = 90
_EPS = 1e-9


def _import_mesh_libraries() -> tuple[Any, Any]:
    """(trimesh, PIL.Image), or ``MissingDependencyError`` naming the extra to install."""
    try:
        import trimesh
        from PIL import Image
    except ImportError as exc:
        raise MissingDependencyError(
            f"writing a GLB mesh needs trimesh and Pillow, which are not installed ({exc.name}): {INSTALL_HINT}"
        ) from None
    return trimesh, Image


def check_mesh_support() -> None:
    """Raise ``MissingDependencyError`` (with the ``pip install`` line) when the ``mesh`` extra is missing."""
    _import_mesh_libraries()


def paper_to_gltf(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Paper-frame points (..., 3) (x right, y forward, z down) → glTF (..., 3) (X, Y, Z) = (x, −z, −y)."""
    points = np.asarray(points, dtype=np.float64)
    return np.stack([points[..., 0], -points[..., 2], -points[..., 1]], axis=-1)


def _floor_triangles(polygon: NDArray[np.float64], grid_m: float) -> NDArray[np.float64]:
    """(T, 3, 2) counter-clockwise triangles covering ``polygon``, cut along a grid through the origin."""
    shape = shapely.make_valid(shapely.Polygon(polygon))  # a no-op for the engine's simple polygons
    low, high = np.floor(polygon.min(axis=0) / grid_m), np.ceil(polygon.max(axis=0) / grid_m)
    xs, ys = np.meshgrid(np.arange(low[0], high[0]) * grid_m, np.arange(low[1], high[1]) * grid_m, indexing="ij")
    cells = shapely.box(xs.ravel(), ys.ravel(), xs.ravel() + grid_m, ys.ravel() + grid_m)
    shapely.prepare(shape)
    pieces = shapely.get_parts(shapely.intersection(cells[shapely.intersects(shape, cells)], shape))
    pieces = shapely.get_parts(pieces[shapely.get_type_id(pieces) == 3])  # polygons only, no touching lines
    triangles = shapely.get_parts(shapely.constrained_delaunay_triangles(pieces))
    corners = shapely.get_coordinates(shapely.get_exterior_ring(triangles)).reshape(-1, 4, 2)[:, :3]
    edge_a, edge_b = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    doubled_area = edge_a[:, 0] * edge_b[:, 1] - edge_a[:, 1] * edge_b[:, 0]
    corners = np.where((doubled_area < 0)[:, None, None], corners[:, ::-1], corners)
    return corners[np.abs(doubled_area) > _EPS * grid_m**2]


def _edge_samples(start: NDArray[np.float64], end: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    """(n, 2) points from ``start`` to ``end`` at most ``step`` radians of azimuth apart, plus the seam crossing."""
    cross = start[0] * end[1] - start[1] * end[0]
    span = abs(np.arctan2(cross, start @ end))
    n = max(1, int(np.ceil(span / step)))
    angles = np.linspace(0.0, 1.0, n + 1)
    delta = end - start
    if abs(cross) > _EPS:  # where the rays at equal azimuth steps meet the wall's line
        a0 = np.arctan2(cross, start @ end)
        directions = _rotate(start / np.linalg.norm(start), a0 * angles)
        t = -(directions[:, 0] * start[1] - directions[:, 1] * start[0]) / (
            directions[:, 0] * delta[1] - directions[:, 1] * delta[0]
        )
    else:
        t = angles
    if start[0] * end[0] < 0:  # crosses x = 0; a crossing at y < 0 is the seam u = ±π
        crossing = start[0] / (start[0] - end[0])
        if start[1] + crossing * delta[1] < 0:
            t = np.append(t, crossing)
    t = np.unique(np.clip(np.append(t, [0.0, 1.0]), 0.0, 1.0))
    t = t[np.append(True, np.diff(t) > 1e-9)]  # no zero-width faces
    t[-1] = 1.0
    return start + t[:, None] * delta


def _rotate(vector: NDArray[np.float64], angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """``vector`` (2,) turned counter-clockwise by each of ``angles`` (n,) → (n, 2)."""
    cos, sin = np.cos(angles), np.sin(angles)
    return np.stack([cos * vector[0] - sin * vector[1], sin * vector[0] + cos * vector[1]], axis=1)


def _wall_triangles(
    polygon: NDArray[np.float64], ceiling_z: float, floor_z: float, step: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Wall triangles (T, 3, 3) paper frame and their inward normals (T, 3), each wall a grid of quads."""
    triangles, normals = [], []
    for start, end in zip(polygon, np.roll(polygon, -1, axis=0)):
        samples = _edge_samples(start, end, step)
        distance = float(np.hypot(samples[:, 0], samples[:, 1]).min()) + _EPS
        span = np.arctan2(floor_z, distance) - np.arctan2(ceiling_z, distance)
        elevations = np.linspace(
            np.arctan2(ceiling_z, distance), np.arctan2(floor_z, distance), int(np.ceil(span / step)) + 1
        )
        levels = distance * np.tan(elevations)
        levels[0], levels[-1] = ceiling_z, floor_z
        grid = np.empty((len(samples), len(levels), 3))
        grid[..., :2], grid[..., 2] = samples[:, None, :], levels[None, :]
        a, b, c, d = grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]
        quads = np.concatenate([np.stack([a, b, c], 2), np.stack([a, c, d], 2)]).reshape(-1, 3, 3)
        direction = (end - start) / (np.linalg.norm(end - start) + _EPS)
        triangles.append(quads)
        normals.append(np.broadcast_to([-direction[1], direction[0], 0.0], (len(quads), 3)))
    return np.concatenate(triangles), np.concatenate(normals)


def _texture_coordinates(triangles: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, 3, 2) glTF (s, t) of paper-frame triangles (T, 3, 3): seam and pole vertices take their face's side."""
    x, y, z = triangles[..., 0], triangles[..., 1], triangles[..., 2]
    r = np.hypot(x, y)
    u = np.arctan2(x, y)
    centre_x = x.mean(axis=1, keepdims=True)
    seam = (np.abs(x) <= _EPS * (1 + r)) & (y < 0)
    u = np.where(seam, np.where(centre_x < 0, -np.pi, np.pi), u)
    pole = r <= _EPS
    others = np.where(pole, np.nan, u)
    u = np.where(
        pole, np.nan_to_num(np.nanmean(np.where(pole.all(1, keepdims=True), 0.0, others), axis=1, keepdims=True)), u
    )
    v = np.arctan2(z, r)
    return np.stack([u / (2 * np.pi) + 0.5, v / np.pi + 0.5], axis=-1)


def _oriented(triangles: NDArray[np.float64], normals: NDArray[np.float64]) -> NDArray[np.float64]:
    """glTF triangles (T, 3, 3) wound counter-clockwise seen from the side their ``normals`` (T, 3) point to."""
    face = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    flip = np.einsum("ij,ij->i", face, normals) < 0
    return np.where(flip[:, None, None], triangles[:, ::-1], triangles)


def _surfaces(layout: Layout, max_angle_deg: float, grid_m: Optional[float]) -> dict[str, NDArray[np.float64]]:
    """Per surface ("floor", "ceiling", "walls"), glTF-frame triangles (T, 3, 3) facing the room's inside."""
    polygon = np.asarray(layout.floor_polygon, dtype=np.float64)
    floor_z, ceiling_z = layout.camera_height, layout.camera_height - layout.layout_height
    step = np.radians(max_angle_deg)
    if grid_m is None:
        area = float(np.prod(np.ptp(polygon, axis=0)))
        grid_m = max(2 * step * min(floor_z, -ceiling_z), np.sqrt(area / _MAX_GRID_CELLS))
    flat = _floor_triangles(polygon, grid_m)
    walls, wall_normals = _wall_triangles(polygon, ceiling_z, floor_z, step)

    def at(z: float) -> NDArray[np.float64]:
        return np.concatenate([flat, np.full((*flat.shape[:2], 1), z)], axis=2)

    parts = {"floor": (at(floor_z), [0.0, 1.0, 0.0]), "ceiling": (at(ceiling_z), [0.0, -1.0, 0.0])}
    parts["walls"] = (walls, paper_to_gltf(wall_normals))
    result = {}
    for name, (triangles, normal) in parts.items():
        normals = np.broadcast_to(np.asarray(normal, dtype=np.float64), (len(triangles), 3))
        result[name] = _oriented(paper_to_gltf(triangles), normals)
    return result


def _indexed(triangles: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """glTF triangles (T, 3, 3) → shared vertices (V, 3), faces (T, 3) and their (s, t) (V, 2).

    Corners are shared where both position and texture coordinate agree (not across the seam).
    """
    st = _texture_coordinates(paper_to_gltf(triangles))
    rows = np.round(np.concatenate([triangles, st], axis=2).reshape(-1, 5), 9)
    unique, inverse = np.unique(rows, axis=0, return_inverse=True)
    return unique[:, :3], inverse.reshape(-1, 3), unique[:, 3:]


def _texture_image(panorama: NDArray[np.uint8], max_width: int, image_module: Any) -> Any:
    """The texture as a PIL JPEG image (trimesh embeds JPEGs as JPEG), at most ``max_width`` wide."""
    height, width = panorama.shape[:2]
    if width > max_width:
        size = (max_width, max(1, round(height * max_width / width)))
        panorama = cv2.resize(panorama, size, interpolation=cv2.INTER_AREA)
    ok, jpeg = cv2.imencode(
        ".jpg", cv2.cvtColor(panorama, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY]
    )
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 BGR image as JPEG
        raise Seg2RegError("OpenCV could not encode the mesh texture as JPEG")
    return image_module.open(io.BytesIO(jpeg.tobytes()))


def _finish_tree(tree: dict[str, Any]) -> None:
    """Unlit material; texture repeating across the seam (s), clamped at the poles (t); linear filters;
    buffer-view targets (what the Khronos glTF validator hints at)."""
    for material in tree.get("materials", []):
        material.setdefault("extensions", {})["KHR_materials_unlit"] = {}
    tree["extensionsUsed"] = sorted({*tree.get("extensionsUsed", []), "KHR_materials_unlit"})
    tree["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 33071}]
    for texture in tree.get("textures", []):
        texture["sampler"] = 0
    tree.setdefault("asset", {})["generator"] = "seg2reg"
    views, accessors = tree.get("bufferViews", []), tree.get("accessors", [])
    for primitive in (p for mesh in tree.get("meshes", []) for p in mesh["primitives"]):
        for index in primitive["attributes"].values():
            views[accessors[index]["bufferView"]]["target"] = 34962  # ARRAY_BUFFER
        views[accessors[primitive["indices"]]["bufferView"]]["target"] = 34963  # ELEMENT_ARRAY_BUFFER


def layout_mesh_glb(
    layout: Layout,
    panorama: NDArray[np.uint8],
    *,
    max_angle_deg: float = DEFAULT_MAX_ANGLE_DEG,
    grid_m: Optional[float] = None,
    max_texture_width: int = DEFAULT_MAX_TEXTURE_WIDTH,
) -> bytes:
    """The room as a textured glTF 2.0 binary (GLB): meshes "floor", "ceiling" and "walls".

    Args:
        layout: the room, metres; the camera at the origin (module docstring for the frame).
        panorama: (H, W, 3) uint8 RGB, the input image (the texture; levelled first by the
            layout's alignment when ``layout.alignment_applied``, as the room is in that frame).
        max_angle_deg: largest azimuth / elevation step of a wall face, degrees.
        grid_m: floor and ceiling grid step, metres; default 2·max_angle (radians) × the
            smaller of the camera's distances to floor and ceiling, coarser for large rooms
            (at most about 8000 cells).
        max_texture_width: wider panoramas are downscaled for the texture, pixels.

    Returns:
        The ``.glb`` file content.

    Raises:
        MissingDependencyError: trimesh or Pillow is missing (``pip install "seg2reg[mesh]"``).
        InvalidImageError: ``panorama`` is not an (H, W, 3) uint8 array.
    """
    trimesh, image_module = _import_mesh_libraries()
    panorama = check_panorama(panorama)
    if layout.alignment_applied and layout.alignment is not None:  # the mesh is in the aligned frame
        panorama = rectify_panorama(panorama, layout.alignment.rotation)
    texture = _texture_image(panorama, max_texture_width, image_module)
    material = trimesh.visual.material.PBRMaterial(
        name="panorama", baseColorTexture=texture, metallicFactor=0.0, roughnessFactor=1.0, doubleSided=False
    )
    scene = trimesh.Scene()
    for name, triangles in _surfaces(layout, max_angle_deg, grid_m).items():
        vertices, faces, st = _indexed(triangles)
        uv = np.stack([st[:, 0], 1.0 - st[:, 1]], axis=1)  # trimesh's origin is bottom-left; it writes 1 − v
        visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
        scene.add_geometry(
            trimesh.Trimesh(vertices, faces, visual=visual, process=False), geom_name=name, node_name=name
        )
    return trimesh.exchange.gltf.export_glb(scene, include_normals=False, tree_postprocessor=_finish_tree)


FORMAT = OutputFormat.on_panorama(
    "mesh",
    "model/gltf-binary",
    ".glb",
    layout_mesh_glb,
    "Textured glTF mesh, GLB",
    extra="mesh",
    check_support=check_mesh_support,
)
