"""USD → scene (placeholder)."""
def read_scene(source, *, options, report, base_dir=None):
    raise NotImplementedError
