description: >-
  Onion skin: pale filled silhouettes of where each moving part was a few frames ago, fading with
  age, drawn behind it (an animator's light-table look; pipelines/globe-ghosts.yaml).
params:
  mode: silhouette
  spacing: 3
  count: 4
  opacity: 0.45
  decay: 0.6
  color: [200, 200, 200]
  min_speed: 40
