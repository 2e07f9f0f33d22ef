description: >-
  Motion arcs: thin white strokes along the trailing edge at the last few positions, the newest
  brightest, as cartoons draw behind a swinging or thrown object.
params:
  mode: trailing_edge
  spacing: 2
  count: 4
  opacity: 0.8
  decay: 0.65
  width: 2.0
  color: [245, 245, 245]
  min_speed: 40
