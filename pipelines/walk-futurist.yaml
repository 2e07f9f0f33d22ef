# A Futurist still of a real walk: ../../shared/data/walk_side_markers (see its SOURCE.txt; local
# testing only). Polygons drawn along the parts on frame 48 (legs apart;
# tests/data/walk_side_markers.polygons.json) go to track.parts directly: snake.fit is left out
# (docs/pivots.md, "Real footage": the snake under development folds the leg outlines; swap `outline`
# for `fit` below, with walk_side_markers.contours.json, to use it) -> pivot.detect -> doll.build
# -> gait.phases -> futurist.still (version-II).
# track.parts holds the near leg (thigh, shin, foot) but loses the torso and the far leg in most
# frames (docs/pivots.md, "Real footage"), so doll.build keeps the near leg's group (unjoined: drop,
# rooted at the best-tracked shin) and logs the parts it drops.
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
  doll:     {type: doll.build, inputs: {tracks: track, pivots: pivots},
             params: {root: shin_near, unjoined: drop}}
  phases:   {type: gait.phases, inputs: {pose: doll.pose, doll: doll.doll}}
  still:
    type: futurist.still
    preset: version-II
    inputs: {video: clip, doll: doll.doll, pose: doll.pose, events: phases}
    params: {path: ../out/walk-futurist/still.png}
  save:     {type: doll.save, inputs: {doll: doll.doll, pose: doll.pose},
             params: {path: ../out/walk-futurist/doll.json}}
