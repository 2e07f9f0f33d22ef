# A Futurist still of a real walk: ../../shared/data/walk_side_markers (see its SOURCE.txt; local
# testing only). Polygons drawn along the parts on frame 48 (legs apart;
# tests/data/walk_side_markers.polygons.json) go to track.parts directly: snake.fit is left out
# (docs/pivots.md, "Real footage": the snake under development folds the leg outlines; swap `outline`
# for `fit` below, with walk_side_markers.contours.json, to use it) -> pivot.detect ->
# track.hinged -> doll.build -> gait.phases -> futurist.still (version-II).
# track.parts holds the near leg (thigh, shin, foot) and the far shin and foot (found on 70-81 of
# 97 frames) but loses the far thigh, dark jeans over dark jeans, on 74 (docs/tracking.md "Real
# footage"); track.hinged brings the far thigh back about the hip, and doll.build keeps what is
# joined (unjoined: drop, rooted at the best-tracked shin): no knee joins the far shin to the far
# thigh, so the far shin and foot are dropped (docs/hinge.md "Real walk").
pipeline: walk-futurist
nodes:
  clip:     {type: video.read, params: {path: ../../shared/data/walk_side_markers/walk_side_markers.mp4}}
  outline:  {type: contours.load, params: {path: ../tests/data/walk_side_markers.polygons.json}}
  track:
    type: track.parts
    inputs: {video: clip, polygons: outline}
    # dark jeans: few corners; a side-on walk does not change size (tests/test_real_footage.py WALKER)
    params: {min_corners: 3, corner_quality: 0.001, min_corner_strength: 0.0001, allow_scale: false,
             track_correlation: 0.3, recover_correlation: 0.5}
  # thigh and shin meet across the knee: a wider inside test
  pivots:   {type: pivot.detect, inputs: {tracks: track}, params: {margin_px: 12}}
  # the far leg behind the near one, as rotations about the hip and knee; real cloth costs more
  # than synth at the tracked poses (median 7.0 grey levels), and the cost limit follows it (12.3,
  # docs/hinge.md step 5): the far thigh joins; the far shin's hinge on it costs 12.9
  hinged:   {type: track.hinged, inputs: {video: clip, tracks: track, pivots: pivots}}
  doll:     {type: doll.build, inputs: {tracks: hinged.tracks, pivots: hinged.pivots},
             params: {root: shin_near, unjoined: drop}}
  # what was tracked (green) or lost (red), and the joints: look here before the still
  tracked:  {type: plot.tracks, inputs: {video: clip, tracks: hinged.tracks, pivots: hinged.pivots},
             params: {path: ../out/walk-futurist/tracks.png}}
  phases:   {type: gait.phases, inputs: {pose: doll.pose, doll: doll.doll}}
  still:
    type: futurist.still
    preset: version-II
    inputs: {video: clip, doll: doll.doll, pose: doll.pose, events: phases}
    params: {path: ../out/walk-futurist/still.png}
  save:     {type: doll.save, inputs: {doll: doll.doll, pose: doll.pose},
             params: {path: ../out/walk-futurist/doll.json}}
