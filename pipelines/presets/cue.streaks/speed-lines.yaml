description: >-
  Speed lines: more, longer and thinner streaks than the default, fading out behind the part, for
  a fast move that should read as a blur of speed.
params:
  length_frames: 14
  count: 4
  spacing: 7
  width: 2.0
  opacity: 0.75
  stagger: 0.5
