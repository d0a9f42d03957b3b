"""glTF → scene: a read context (document, options, report) and the passes that
translate it, each returning a value (materials, rig, geometry, points, clips)."""
