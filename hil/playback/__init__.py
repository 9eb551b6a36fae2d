"""Playing sessions back: replay of a recording, and the live rerun viewer."""
