"""Scene → glTF: the writer and the buffers, materials, meshes, skins and animations it emits."""
