"""Offscreen OpenGL drawing of posed tiles (moderngl; headless through EGL).

One orthographic camera frames every pose of the sheet, seen from the front (+Z),
30° to the right and 20° above. Lighting is one directional light plus ambient,
two-sided; colour is the material's diffuse times its texture, like the editor's
modulated fixed-function drawing.
"""

from __future__ import annotations

import io
import math
import threading
from typing import Any

import numpy as np

from ..images import ImageError, texture_image
from ..report import UsageError
from ..scene import Material, Scene, default_material
from ._poses import PosedTile

#: Picture background (RGB 0–255): bluish, so no grey or lit grey matches it.
BACKGROUND = (32, 40, 56)
AZIMUTH_DEG = 30.0
ELEVATION_DEG = 20.0
#: Free border around the framed model, as a fraction of its extent.
MARGIN = 0.06
AMBIENT = 0.32
SAMPLES = 4
MAX_TEXTURE_SIDE = 2048

_VERTEX_SHADER = """
#version 330
uniform mat4 view_projection;
uniform mat3 view_rotation;
in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
out vec3 v_normal;
out vec2 v_uv;
void main() {
    gl_Position = view_projection * vec4(in_position, 1.0);
    v_normal = view_rotation * in_normal;
    v_uv = in_uv;
}
"""

_FRAGMENT_SHADER = """
#version 330
uniform sampler2D image;
uniform bool textured;
uniform vec3 diffuse;
uniform vec3 light;
uniform float ambient;
in vec3 v_normal;
in vec2 v_uv;
out vec4 colour;
void main() {
    vec3 n = normalize(v_normal);
    if (dot(n, n) < 0.5) n = vec3(0.0, 0.0, 1.0);
    if (n.z < 0.0) n = -n;  // two-sided: light the side the camera sees
    vec3 base = diffuse;
    if (textured) base *= texture(image, v_uv).rgb;
    float lit = ambient + (1.0 - ambient) * max(dot(n, light), 0.0);
    colour = vec4(base * lit, 1.0);
}
"""

_context_lock = threading.Lock()
_contexts: dict[int, Any] = {}


def _context() -> Any:
    """One standalone OpenGL context per thread, created on first use (costly)."""
    try:
        import moderngl
    except ImportError:
        raise UsageError("previews need the optional extra: pip install 'mm3d2x[preview]'") from None
    key = threading.get_ident()
    with _context_lock:
        ctx = _contexts.get(key)
        if ctx is None:
            errors = []
            for backend in ("egl", None):  # headless EGL first, then the platform's default
                try:
                    settings: dict[str, Any] = {} if backend is None else {"backend": backend}
                    ctx = moderngl.create_standalone_context(require=330, **settings)
                    break
                except Exception as exc:  # each backend fails in its own way
                    errors.append(str(exc))
            if ctx is None:
                raise UsageError("no offscreen OpenGL 3.3 context could be created "
                                 f"(EGL, e.g. Mesa's libegl-mesa0, is needed): {errors[0]}")
            _contexts[key] = ctx
    return ctx


def _rotation_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def _rotation_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


def view_rotation() -> np.ndarray:
    """World → view rotation: the camera looks down the view's −Z."""
    return _rotation_x(math.radians(ELEVATION_DEG)) @ _rotation_y(-math.radians(AZIMUTH_DEG))


def framing(points: np.ndarray, aspect: float) -> np.ndarray:
    """The 4×4 orthographic view-projection that fits ``points`` (N, 3) into a picture
    of width/height ``aspect`` with the margin around them."""
    rot = view_rotation()
    view = points @ rot.T if len(points) else np.zeros((1, 3))
    lo, hi = view.min(axis=0), view.max(axis=0)
    centre = (lo + hi) / 2.0
    half = (hi - lo) / 2.0
    extent = max(float(half[0]), float(half[1]) * aspect)
    if not extent > 0.0:
        extent = max(float(half.max()), 1.0)
    half_w = extent * (1.0 + 2.0 * MARGIN)
    half_h = half_w / aspect
    half_d = max(float(half[2]), 1e-9 * extent) * 1.5
    scale = np.diag([1.0 / half_w, 1.0 / half_h, -1.0 / half_d])
    out = np.eye(4)
    out[:3, :3] = scale @ rot
    out[:3, 3] = -(scale @ centre)
    return out


class TileRenderer:
    """Draws the tiles of one sheet: the mesh split by material, one camera for all."""

    background = BACKGROUND

    def __init__(self, scene: Scene, size: tuple[int, int], tiles: list[PosedTile]) -> None:
        self.scene = scene
        self.size = size
        self.ctx = _context()
        tris = np.asarray(scene.triangles, dtype=np.int64).reshape(-1, 3)
        used = np.unique(tris) if len(tris) else np.zeros(0, np.int64)
        every = np.concatenate([t.positions[used] for t in tiles]) if len(used) else np.zeros((0, 3))
        self.view_projection = framing(every, size[0] / size[1])
        self._order, self._ranges = _material_batches(scene)
        self._tris = tris[self._order]
        uvs = np.asarray(scene.uvs, dtype=np.float64).reshape(-1, 3, 2)
        if uvs.shape[0] != tris.shape[0]:
            uvs = np.zeros((tris.shape[0], 3, 2))
        self._uvs = uvs[self._order].reshape(-1, 2)
        self._resources: list[Any] = []
        self._textures: dict[int, Any] = {}
        self.program = self._keep(self.ctx.program(vertex_shader=_VERTEX_SHADER,
                                                   fragment_shader=_FRAGMENT_SHADER))
        w, h = size
        samples = min(SAMPLES, int(self.ctx.max_samples))
        self.msaa = self._keep(self.ctx.framebuffer(
            color_attachments=[self._keep(self.ctx.renderbuffer((w, h), 4, samples=samples))],
            depth_attachment=self._keep(self.ctx.depth_renderbuffer((w, h), samples=samples))))
        self.resolved = self._keep(self.ctx.framebuffer(
            color_attachments=[self._keep(self.ctx.renderbuffer((w, h), 4))]))

    def _keep(self, resource: Any) -> Any:
        self._resources.append(resource)
        return resource

    def _texture(self, index: int) -> Any | None:
        if index in self._textures:
            return self._textures[index]
        tex = None
        try:
            image = texture_image(self.scene.textures[index])
        except (ImageError, IndexError):
            image = None
        if image is not None:
            from PIL import Image

            with Image.open(io.BytesIO(image.data)) as img:
                rgb = img.convert("RGB")
            rgb.thumbnail((MAX_TEXTURE_SIDE, MAX_TEXTURE_SIDE))
            # Scene UVs have their origin at the image's lower left: upload bottom row first.
            rgb = rgb.transpose(Image.Transpose.FLIP_TOP_BOTTOM)
            tex = self._keep(self.ctx.texture(rgb.size, 3, rgb.tobytes()))
            tex.build_mipmaps()
        self._textures[index] = tex
        return tex

    def draw(self, tile: PosedTile) -> np.ndarray:
        """The tile's picture, (H, W, 3) uint8, top row first."""
        ctx = self.ctx
        corners = np.asarray(tile.positions, dtype=np.float64)[self._tris].reshape(-1, 3)
        normals = np.asarray(tile.normals, dtype=np.float64).reshape(-1, 3, 3)[self._order]
        data = np.hstack([corners, normals.reshape(-1, 3), self._uvs]).astype("f4")
        self.program["view_projection"].write(self.view_projection.T.astype("f4").tobytes())
        self.program["view_rotation"].write(view_rotation().T.astype("f4").tobytes())
        light = np.array([-0.45, 0.6, 0.66])
        self.program["light"].value = tuple(light / np.linalg.norm(light))
        self.program["ambient"].value = AMBIENT
        self.msaa.use()
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)
        ctx.clear(*(c / 255.0 for c in self.background), 1.0, depth=1.0)
        if len(data):
            vbo = ctx.buffer(data.tobytes())
            vao = ctx.vertex_array(self.program, [(vbo, "3f 3f 2f", "in_position", "in_normal",
                                                   "in_uv")])
            try:
                for material, first, count in self._ranges:
                    self._set_material(material)
                    vao.render(vertices=count * 3, first=first * 3)
            finally:
                vao.release()
                vbo.release()
        ctx.copy_framebuffer(self.resolved, self.msaa)
        w, h = self.size
        pixels = np.frombuffer(self.resolved.read(components=3), dtype=np.uint8)
        return pixels.reshape(h, w, 3)[::-1].copy()

    def _set_material(self, material: Material) -> None:
        self.program["diffuse"].value = tuple(float(c) for c in material.diffuse[:3])
        tex = self._texture(material.texture) if material.texture is not None else None
        self.program["textured"].value = tex is not None
        if tex is not None:
            tex.repeat_x = not material.clamp_s
            tex.repeat_y = not material.clamp_t
            tex.use(0)
            self.program["image"].value = 0

    def release(self) -> None:
        for resource in reversed(self._resources):
            resource.release()
        self._resources.clear()


def _material_batches(scene: Scene) -> tuple[np.ndarray, list[tuple[Material, int, int]]]:
    """Triangle order grouped by material, and (material, first, count) per batch."""
    tri_group = scene.triangle_groups()
    mat_of_group = np.array([-1 if g.material is None or not 0 <= g.material < len(scene.materials)
                             else g.material for g in scene.groups] + [-1], dtype=np.int64)
    mats = mat_of_group[tri_group]  # tri_group -1 picks the trailing -1
    order = np.argsort(mats, kind="stable")
    ranges: list[tuple[Material, int, int]] = []
    sorted_mats = mats[order]
    for m in np.unique(sorted_mats):
        idx = np.flatnonzero(sorted_mats == m)
        material = scene.materials[int(m)] if m >= 0 else default_material()
        ranges.append((material, int(idx[0]), int(idx.size)))
    return order, ranges
