"""glTF 2.0 backend (.glb, .gltf + .bin)."""
