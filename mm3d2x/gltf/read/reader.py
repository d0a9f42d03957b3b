"""glTF → scene: reads back everything the writer writes (extras restore what glTF
cannot hold) and ordinary glTF whose content MM3D can hold, reporting the rest."""

from __future__ import annotations

from pathlib import Path

from ...options import ReadOptions
from ...report import MM3DError, Report
from ...scene import Scene, SourceInfo
from .clips import ClipsPart
from .document import GltfFormatError, decoded_extensions, parse_gltf
from .materials import MaterialsPart

__all__ = ["read_gltf"]


def read_gltf(source: Path | bytes, *, options: ReadOptions, report: Report,
              base_dir: Path | None) -> Scene:
    """Parse a glTF asset and translate it into a scene."""
    doc = parse_gltf(source, base_dir)
    try:
        return _SceneReader(doc, options, report).read()
    except MM3DError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        raise GltfFormatError(f"unusable glTF content ({type(exc).__name__}: {exc})",
                              file=doc.name) from exc


class _SceneReader(MaterialsPart, ClipsPart):
    """Translates one parsed asset."""

    def read(self) -> Scene:
        """The whole scene: textures, materials, joints, geometry, points, clips, metadata."""
        scene = Scene(name=self._model_name())
        scene.meters_per_unit = 1.0  # glTF lengths are metres
        scene.source = SourceInfo(format="gltf", version=str(self.tree["asset"].get("version")),
                                  path=None if self.doc.name == "<bytes>" else Path(self.doc.name))
        scene.textures, texture_of_image = self._textures()
        scene.materials, default_materials, material_map = self._materials(texture_of_image)
        for index, stored in self.texture_paths.items():
            scene.textures[index].path = stored
        self.skin_index = self._chosen_skin()
        self.joint_nodes = self._joint_nodes()
        scene.joints = self._joints()
        geo = self._geometry(scene, material_map, default_materials)
        scene.positions, scene.triangles, scene.uvs = geo.positions, geo.triangles, geo.uvs
        scene.groups = geo.groups
        scene.vertex_influences = geo.influences
        self.point_nodes = self._point_nodes()
        scene.points, scene.point_influences = self._points(len(scene.joints))
        self._clips(scene, geo)
        scene.metadata = self._metadata()
        self._report_unsupported()
        return scene

    def _report_unsupported(self) -> None:
        for kind in ("cameras",):
            if self.tree.get(kind):
                self.report.info("content-dropped", f"{len(self.tree[kind])} {kind} dropped")
        used = sorted(set(self.tree.get("extensionsUsed", [])) - decoded_extensions())
        if used:
            self.report.info("extensions-ignored",
                             "extensions not interpreted: " + ", ".join(sorted(used)))
        meshes = self.doc.items("meshes")
        weighted = [i for i, n in enumerate(self.nodes) if "mesh" in n and self.reachable[i]
                    and any(float(w) != 0 for w in (n.get("weights")
                                                    or meshes[int(n["mesh"])].get("weights")
                                                    or []))]
        if weighted and not self.own:
            self.report.info("morph-weights-ignored",
                             "node morph weights of the rest pose ignored (base shape used)")
        if self.doc.items("skins") and len(self.doc.items("skins")) > 1 and self.skin_index is None:
            self.report.warn("skeleton-extra-dropped", "skins without skinned meshes ignored")
