"""glTF → scene: the reader's passes (document, nodes, skeleton, materials, geometry, clips)."""
