"""Authoring straight into one Sdf layer: prims, attributes with the types and
variability the UsdGeom / UsdSkel / UsdShade schemas give them, relationships, applied
API schemas, and a variant as the edit target.

The writer needs no composed stage: what it writes is a handful of prims and large
arrays, so it writes the specs itself, as the schema calls would, and the USD library's
stage, schema and shading modules are never loaded for a .usda / .usdc write.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from pxr import Sdf

UNIFORM = Sdf.VariabilityUniform
VARYING = Sdf.VariabilityVarying
T = Sdf.ValueTypeNames


class Author:
    """Writes specs into ``layer`` at the current edit target: the layer's own
    namespace, or (inside :meth:`variant`) one variant of a prim, where the prims
    below it get ``over`` specs as they are needed."""

    def __init__(self, layer: Sdf.Layer) -> None:
        self.layer = layer
        self._variant: tuple[Sdf.Path, Sdf.Path] | None = None

    def map(self, path: Sdf.Path) -> Sdf.Path:
        """``path`` at the edit target."""
        if self._variant is None:
            return path
        owner, inside = self._variant
        return path.ReplacePrefix(owner, inside)

    def prim(self, path: Sdf.Path) -> Sdf.PrimSpec:
        """The prim's spec at the edit target (``over`` specs made where missing)."""
        mapped = self.map(path)
        spec = self.layer.GetPrimAtPath(mapped)
        return spec if spec else Sdf.CreatePrimInLayer(self.layer, mapped)

    def define(self, path: Sdf.Path, type_name: str) -> Sdf.PrimSpec:
        """``def <type_name>`` at ``path``."""
        spec = self.prim(path)
        spec.specifier = Sdf.SpecifierDef
        spec.typeName = type_name
        return spec

    def attribute(self, prim: Sdf.Path, name: str, type_name: Sdf.ValueTypeName,
                  variability: Sdf.Variability = VARYING) -> Attribute:
        """A handle on the attribute ``name`` of ``prim``; its spec is made now."""
        attr = Attribute(self, prim.AppendProperty(name), type_name, variability)
        attr.spec()
        return attr

    def relationship(self, prim: Sdf.Path, name: str, targets: list[Sdf.Path]) -> None:
        """The relationship ``name`` of ``prim`` with exactly ``targets``."""
        owner = self.prim(prim)
        spec = self.layer.GetRelationshipAtPath(owner.path.AppendProperty(name))
        if not spec:
            spec = Sdf.RelationshipSpec(owner, name, False)
        spec.targetPathList.explicitItems = list(targets)

    def apply_schema(self, prim: Sdf.Path, schema: str) -> None:
        """Add ``schema`` to the prim's prepended ``apiSchemas``."""
        spec = self.prim(prim)
        current = spec.GetInfo("apiSchemas") if spec.HasInfo("apiSchemas") else None
        items = list(current.prependedItems) if current is not None else []
        if schema not in items:
            spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=[*items, schema]))

    def set_custom_data(self, prim: Sdf.Path, key_path: str, value: Any) -> None:
        """``customData`` entry at ``key_path`` (``:`` separates nested dictionaries)."""
        spec = self.prim(prim)
        data = dict(spec.customData)
        *parents, last = key_path.split(":")
        level = data
        for key in parents:
            level[key] = dict(level.get(key, {}))
            level = level[key]
        level[last] = value
        spec.customData = data

    @contextmanager
    def variant(self, owner: Sdf.Path, variant_set: str, name: str) -> Iterator[None]:
        """Make the variant ``{variant_set=name}`` of ``owner`` the edit target."""
        previous = self._variant
        self._variant = (owner, owner.AppendVariantSelection(variant_set, name))
        try:
            yield
        finally:
            self._variant = previous


class Attribute:
    """One attribute, authored at its author's current edit target."""

    def __init__(self, author: Author, path: Sdf.Path, type_name: Sdf.ValueTypeName,
                 variability: Sdf.Variability) -> None:
        self.author, self.path = author, path
        self.type_name, self.variability = type_name, variability

    def spec(self) -> Sdf.AttributeSpec:
        """The spec at the edit target (made when missing, as a schema attribute is)."""
        layer = self.author.layer
        mapped = self.author.map(self.path)
        spec = layer.GetAttributeAtPath(mapped)
        if not spec:
            owner = self.author.prim(self.path.GetPrimPath())
            spec = Sdf.AttributeSpec(owner, self.path.name, self.type_name, self.variability)
        return spec

    def set(self, value: Any, code: float | None = None) -> None:
        """The default (``code`` None) or the time sample at ``code``."""
        spec = self.spec()
        if code is None:
            spec.default = value
        else:
            self.author.layer.SetTimeSample(spec.path, float(code), value)

    def set_info(self, key: str, value: Any) -> None:
        self.spec().SetInfo(key, value)

    def connect(self, source: Sdf.Path) -> None:
        """Connected to exactly ``source`` (an attribute path)."""
        self.spec().connectionPathList.explicitItems = [source]

    def clear_default(self) -> None:
        """Remove the default at the edit target, if there is one."""
        spec = self.author.layer.GetAttributeAtPath(self.author.map(self.path))
        if spec:
            spec.ClearDefaultValue()
