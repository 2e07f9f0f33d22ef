description: >-
  Rubbery drag: parts bend against their angular acceleration 2.5x the default and up to a fifth
  of their length, so a fast swing visibly lags at the tip (the demo's beater).
params:
  bend_gain: 0.01
  max_bend: 0.2
