description: >-
  The "Monty Python" walk of the paper's Fig. 7: swing legs, arms and torso more than doubled
  along their principal axes, a little extra detail; planted feet stay on the floor by moving the
  root, so the torso's lean is exaggerated too (plant: root).
params:
  exaggeration: 2.2
  detail_gain: 1.2
  smooth_frames: 8
  taper_frames: 8
  hold_ramp_frames: 3
  plant: root
