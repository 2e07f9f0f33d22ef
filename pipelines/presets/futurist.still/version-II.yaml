description: >-
  After Duchamp's "Nude Descending a Staircase, No. 2" (1912): ochres and browns on a dark umber
  ground, denser planes, bold near-black edges, cream dotted streak-lines. Differs from version-I only
  in colours, opacities and line widths.
params:
  paper_color: [34, 54, 78]
  hull_color_near: [112, 186, 226]
  hull_color_far: [30, 64, 108]
  hull_opacity: 0.55
  hull_opacity_far: 0.35
  far_brightness: 0.55
  edge_color: [14, 20, 30]
  edge_opacity: 0.72
  edge_width: 2.2
  ghost_color: [170, 214, 240]
  ghost_opacity: 0.6
  ghost_width: 1.8
  streak_color: [222, 238, 248]
  streak_opacity: 0.85
  streak_width: 1.8
  streak_dash: 5
