description: >-
  Wind-up: a held pause, a long slow draw-back (skew > 0.5, as Richard Williams advises) and a
  late release; deeper than snappy, over a longer working interval.
params:
  pause: 0.15
  skew: 0.65
  release: 0.85
  emphasis: 0.01
  min_working_frames: 20
