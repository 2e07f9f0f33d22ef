description: >-
  Snappy anticipation for fast swings (a metronome, a kick): almost no pause, a short sharp
  draw-back against the coming acceleration, then a quick release that snaps to catch up.
params:
  pause: 0.05
  skew: 0.45
  release: 0.7
  emphasis: 0.006
  min_working_frames: 10
