"""Scene → USD: the stage writer (rig, meshes, materials, clips, timeline) and usdz packaging."""
