"""USD → scene: the stage reader and its geometry, material and skeleton passes."""
