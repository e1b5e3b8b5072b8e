"""Blender → core adapter: evaluated mesh objects as numpy arrays (:class:`AdaptedScene`).

This is the one place where Blender geometry crosses into the core. It reads each object's
evaluated mesh (depsgraph: modifiers, shape keys and constraints applied; for curves, surfaces,
texts and metaballs the mesh Blender tessellates them into, :data:`GEOMETRY_TYPES`, so they
render as Blender renders them instead of being left out) with ``foreach_get``
and ``loop_triangles``, transforms it to world space (metres), and returns

* ``geometry``: the core's :class:`~..leopol_addon.imaging.scene.SceneGeometry` — shared vertex
  array, triangles (winding preserved, so the geometric normal ``(v1-v0)×(v2-v0)`` points out
  even for mirrored objects, whose winding is flipped here), per-triangle material index into
  ``geometry.materials`` (:class:`SurfaceOptics`), per-triangle source polygon (``face_index``)
  and object (``object_index``);
* per-material bookkeeping (which Blender material each optics entry came from, and which
  slots fell back to the default optics);
* ``polygon_*``: the same per source polygon (area-weighted normal, centroid, material), for
  operators that write per-face attributes.

Ray casters (imaging) use ``geometry``; per-face operators use the polygon arrays. Nothing here
loops over faces in Python: the loops are over objects and material slots.
"""

from dataclasses import dataclass

import bpy
import numpy as np
from numpy.typing import NDArray

from ..leopol_addon.errors import LeopolError
from ..leopol_addon.imaging.scene import SceneGeometry
from ..leopol_addon.optics.materials import get_material
from ..leopol_addon.optics.spec import SurfaceOptics
from . import properties

DEFAULT_OPTICS_NAME = "leopol default (Al, sigma 0.2)"
#: Object types whose evaluated geometry is a mesh (``Object.to_mesh``) that renders: meshes,
#: and curves, NURBS surfaces, text and metaballs, which Blender tessellates.
GEOMETRY_TYPES = ('MESH', 'CURVE', 'SURFACE', 'FONT', 'META')


def default_optics(wavelength_nm: float) -> SurfaceOptics:
    """Optics for materials without leopol settings: generic aluminium, sigma 0.2."""
    n, k = get_material(properties.DEFAULT_PRESET).nk(wavelength_nm)
    return SurfaceOptics(DEFAULT_OPTICS_NAME, n, k, properties.DEFAULT_SIGMA, 0.0)


def material_optics(material: bpy.types.Material, wavelength_nm: float) -> SurfaceOptics:
    """The :class:`SurfaceOptics` of a leopol-enabled material at the wavelength (nm).

    A preset's n and k come from the library at the wavelength (the UI fields show the same);
    CUSTOM uses the fields. Invalid values raise :class:`LeopolError` naming the material.
    """
    s = material.leopol
    if s.preset == properties.CUSTOM:
        n, k = s.n, s.k
    else:
        try:
            n, k = get_material(s.preset).nk(wavelength_nm)
        except LeopolError as err:
            raise LeopolError(f"material {material.name!r} (preset {s.preset}): {err}") from None
    model = s.model_name()
    try:
        return SurfaceOptics(material.name, float(n), float(k), float(s.sigma),
                             float(s.diffuse_albedo), model,
                             float(s.volume_albedo) if model == "maxwell_beard" else 0.0)
    except LeopolError as err:
        raise LeopolError(f"material {material.name!r}: {err}") from None


@dataclass(frozen=True)
class AdaptedScene:
    """World-space arrays of a set of Blender mesh objects (see the module docstring).

    material_names: Blender material name per entry of ``geometry.materials`` (None for the
    default optics); defaulted: "object: slot" descriptions of slots that got the default;
    polygon_object, polygon_index: (P,) object index and polygon index (in that object's
    evaluated mesh) of each source polygon; polygon_normal: (P, 3) unit area-weighted normals;
    polygon_center: (P, 3) area-weighted centroids (m); polygon_material: (P,) indices into
    ``geometry.materials``; polygon_counts: polygons per object.
    """

    geometry: SceneGeometry
    material_names: tuple[str | None, ...]
    defaulted: tuple[str, ...]
    polygon_object: NDArray[np.int64]
    polygon_index: NDArray[np.int64]
    polygon_normal: NDArray[np.float64]
    polygon_center: NDArray[np.float64]
    polygon_material: NDArray[np.int64]
    polygon_counts: tuple[int, ...]

    def polygon_slice(self, object_index: int) -> slice:
        """Rows of the polygon arrays that belong to object ``object_index``."""
        start = sum(self.polygon_counts[:object_index])
        return slice(start, start + self.polygon_counts[object_index])


def _read(collection: bpy.types.bpy_prop_collection, attr: str, width: int,
          dtype: type) -> NDArray:
    arr = np.empty(len(collection) * width, dtype=dtype)
    collection.foreach_get(attr, arr)
    return arr.reshape(-1, width) if width > 1 else arr


def adapt_objects(depsgraph: bpy.types.Depsgraph, objects: list[bpy.types.Object],
                  wavelength_nm: float, *, evaluated: bool = True,
                  shading_normals: bool = False) -> AdaptedScene:
    """Arrays of ``objects`` as the depsgraph evaluates them, world space: meshes, and the
    curves, surfaces, texts and metaballs of :data:`GEOMETRY_TYPES` through the mesh Blender
    evaluates for them (what its renderers draw; a curve without bevel or extrusion has no
    faces and adds nothing).

    evaluated=False reads the original mesh data (no modifiers) with the evaluated world
    matrix, for writing attributes onto the original polygons. shading_normals=True also
    fills ``geometry.smooth_normals`` (T, 3, 3): each triangle corner's shading normal as
    Blender shades it (Shade Smooth/Flat, auto smooth, custom normals), world space, unit.
    Raises :class:`LeopolError` for an object of another type (a non-mesh with
    evaluated=False) or a material with invalid optics.
    """
    allowed = GEOMETRY_TYPES if evaluated else ('MESH',)
    for obj in objects:
        if obj.type not in allowed:
            raise LeopolError(f"object {obj.name!r} is a {obj.type}, not a mesh"
                              + (" (nor a curve, surface, text or metaball)" if evaluated
                                 else ""))
    optics: list[SurfaceOptics] = []
    names: list[str | None] = []
    defaulted: list[str] = []
    verts, tris, mats, faces, owners, corner_normals = [], [], [], [], [], []
    p_obj, p_idx, p_mat, p_counts = [], [], [], []
    offset = 0

    def optics_index(material: bpy.types.Material | None, where: str) -> int:
        if material is None or not material.leopol.enabled:
            defaulted.append(where if material is None else f"{where} ({material.name})")
            key = None
        else:
            key = material.name
        if key not in names:
            names.append(key)
            optics.append(default_optics(wavelength_nm) if key is None
                          else material_optics(material, wavelength_nm))
        return names.index(key)

    for oi, obj in enumerate(objects):
        obj_eval = obj.evaluated_get(depsgraph)
        mesh = obj_eval.to_mesh() if evaluated else obj.data
        try:
            mesh.calc_loop_triangles()
            co = _read(mesh.vertices, "co", 3, np.float64)
            tri = _read(mesh.loop_triangles, "vertices", 3, np.int64)
            tri_poly = _read(mesh.loop_triangles, "polygon_index", 1, np.int64)
            tri_mat = _read(mesh.loop_triangles, "material_index", 1, np.int64)
            n_poly = len(mesh.polygons)
            if shading_normals:
                if hasattr(mesh, "calc_normals_split"):  # Blender < 4.1 computes them on demand
                    mesh.calc_normals_split()
                split = _read(mesh.loop_triangles, "split_normals", 9, np.float64)
        finally:
            if evaluated:
                obj_eval.to_mesh_clear()
        matrix = np.array(obj_eval.matrix_world, dtype=np.float64)
        world = co @ matrix[:3, :3].T + matrix[:3, 3]
        if shading_normals:  # object → world: the inverse transpose, then unit length
            normal_matrix = np.linalg.inv(matrix[:3, :3]).T
            sn = split.reshape(-1, 3, 3) @ normal_matrix.T
            sn /= np.maximum(np.linalg.norm(sn, axis=2, keepdims=True), 1e-300)
        if np.linalg.det(matrix[:3, :3]) < 0:  # mirrored: keep normals pointing outward
            tri = tri[:, ::-1]
            if shading_normals:
                sn = sn[:, ::-1]
        if shading_normals:
            corner_normals.append(sn)
        # The original materials: their leopol settings, not the depsgraph's copies, which
        # keep stale values until something tags the material for an update.
        slots = [None if slot.material is None else slot.material.original
                 for slot in obj_eval.material_slots]
        if slots:
            slot_map = np.array([optics_index(m, f"{obj.name}: slot {i}")
                                 for i, m in enumerate(slots)], dtype=np.int64)
            tri_mat = slot_map[np.clip(tri_mat, 0, len(slots) - 1)]
        else:
            tri_mat = np.full(len(tri), optics_index(None, f"{obj.name}: no material"), np.int64)
        verts.append(world)
        tris.append(tri + offset)
        offset += len(world)
        mats.append(tri_mat)
        faces.append(tri_poly)
        owners.append(np.full(len(tri), oi, np.int64))
        poly_mat = np.zeros(n_poly, np.int64)
        poly_mat[tri_poly] = tri_mat
        p_obj.append(np.full(n_poly, oi, np.int64))
        p_idx.append(np.arange(n_poly, dtype=np.int64))
        p_mat.append(poly_mat)
        p_counts.append(n_poly)

    def cat(parts: list[NDArray], shape: tuple[int, ...], dtype: type) -> NDArray:
        return np.concatenate(parts) if parts else np.zeros(shape, dtype)

    geometry = SceneGeometry(
        vertices=cat(verts, (0, 3), np.float64), triangles=cat(tris, (0, 3), np.int64),
        material_index=cat(mats, (0,), np.int64), materials=tuple(optics),
        face_index=cat(faces, (0,), np.int64), object_index=cat(owners, (0,), np.int64),
        object_names=tuple(obj.name for obj in objects),
        smooth_normals=cat(corner_normals, (0, 3, 3), np.float64) if shading_normals
        else None)
    # Per source polygon: sum triangle area vectors and area-weighted centroids.
    counts = np.array(p_counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    row = starts[geometry.object_index] + geometry.face_index
    corners = geometry.corners()
    area_vec = 0.5 * np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    area = np.linalg.norm(area_vec, axis=1)
    total = int(counts.sum())
    normal = np.zeros((total, 3))
    center = np.zeros((total, 3))
    weight = np.zeros(total)
    np.add.at(normal, row, area_vec)
    np.add.at(center, row, corners.mean(axis=1) * area[:, None])
    np.add.at(weight, row, area)
    length = np.linalg.norm(normal, axis=1)
    normal /= np.where(length > 0, length, 1.0)[:, None]
    center /= np.where(weight > 0, weight, 1.0)[:, None]
    return AdaptedScene(
        geometry=geometry, material_names=tuple(names), defaulted=tuple(defaulted),
        polygon_object=cat(p_obj, (0,), np.int64), polygon_index=cat(p_idx, (0,), np.int64),
        polygon_normal=normal, polygon_center=center,
        polygon_material=cat(p_mat, (0,), np.int64), polygon_counts=tuple(p_counts))


def scene_mesh_objects(scene: bpy.types.Scene, view_layer: bpy.types.ViewLayer | None = None,
                       *, types: tuple[str, ...] = GEOMETRY_TYPES) -> list[bpy.types.Object]:
    """Visible objects of the scene with surface geometry (the renderable target: meshes,
    curves, surfaces, texts, metaballs; ``types=('MESH',)`` for meshes only), in a stable
    (name) order."""
    objs = [o for o in scene.objects if o.type in types and not o.hide_render
            and (view_layer is None or o.visible_get(view_layer=view_layer))]
    return sorted(objs, key=lambda o: o.name)
