"""The MM3D codec: bytes ⇄ scene graph (read 1.0–1.7, write 1.7)."""
