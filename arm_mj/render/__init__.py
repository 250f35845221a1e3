"""The render layer: the OpenGL back-end choice for entry points (gl) and
annotated episode videos (recording). Imports the env layer only."""
