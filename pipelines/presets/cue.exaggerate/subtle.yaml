description: >-
  Subtle caricature: a quarter more of the main motion, detail untouched, feet held on the floor.
params:
  exaggeration: 1.25
  detail_gain: 1.0
  hold_ramp_frames: 4
