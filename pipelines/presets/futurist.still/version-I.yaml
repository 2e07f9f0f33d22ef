description: >-
  After Duchamp's "Nude Descending a Staircase, No. 1" (1911): cool grey-greens, pale translucent
  planes, thin dark edges and thin dark streak-lines. Differs from version-II only in colours,
  opacities and line widths.
params:
  paper_color: [104, 122, 108]
  hull_color_near: [168, 204, 186]
  hull_color_far: [66, 92, 78]
  hull_opacity: 0.38
  hull_opacity_far: 0.22
  far_brightness: 0.65
  edge_color: [36, 52, 42]
  edge_opacity: 0.5
  edge_width: 1.0
  ghost_color: [205, 228, 218]
  ghost_opacity: 0.45
  ghost_width: 1.0
  streak_color: [30, 42, 36]
  streak_opacity: 0.75
  streak_width: 1.0
  streak_dash: 0
