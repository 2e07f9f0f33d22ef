description: >-
  Subtle anticipation: the default timing with a third of the depth, for footage that should
  still read as real.
extends: snappy
params:
  pause: 0.1
  skew: 0.5
  emphasis: 0.002
  min_working_frames: 14
