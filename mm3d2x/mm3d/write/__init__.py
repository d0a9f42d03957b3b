"""Scene → MM3D 1.7 bytes: the section encoders (mesh, rig, images) and the atomic writer."""
