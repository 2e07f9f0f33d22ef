"""Output file params by the format the node writes: the pipeline check refuses a path whose name
ends otherwise (``path: shot.avi`` on a node that writes MP4) before anything runs."""

from __future__ import annotations

from engine.registry import output_file

Mp4File = output_file(".mp4")  # H.264 in MP4 (nodes/video.py VideoWriter)
PngFile = output_file(".png")
JsonFile = output_file(".json")
