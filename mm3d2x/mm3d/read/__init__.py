"""MM3D bytes → scene: the section table, records and the element, rig and animation decoders."""
