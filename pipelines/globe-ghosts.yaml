# A real pendulum with ghosts: the spinning globe of ../../shared/data/pendulum_globe (see its
# SOURCE.txt; no licence stated: local testing only) -> rough outline -> snake.fit -> track.parts
# -> pivot.detect (world pivot from the arc of the bob's centroid, above the frame) -> doll.build
# -> cue.ghosts (fading silhouettes of the last positions) and cue.streaks -> render.video.
# Output under ../out/globe-ghosts/.
pipeline: globe-ghosts
nodes:
  # frames 0-121 are motion- and focus-blurred; the outline is drawn on frame 122 (its file says
  # so), where tracking starts; 600 frames from there
  clip:     {type: video.read, params: {path: ../../shared/data/pendulum_globe/film1_vga.mp4,
                                        stop: 722}}
  outline:  {type: contours.load, params: {path: ../tests/data/pendulum_globe.contours.json}}
  fit:      {type: snake.fit, inputs: {video: clip, contours: outline}}
  track:
    type: track.parts
    inputs: {video: clip, polygons: fit}
    # the ball spins on its string as it swings (its texture turns out of the image plane): rigid,
    # matched by its colour silhouette (tests/test_real_footage.py SPINNING_BOB: lost 0 of 600)
    params: {window: 21, pyramid_levels: 4, track_correlation: -1.0, recover_correlation: 0.2,
             max_photometric: 6.0, allow_scale: false, silhouette: prefer}
  pivots:   {type: pivot.detect, inputs: {tracks: track}}
  doll:     {type: doll.build, inputs: {tracks: track, pivots: pivots}}
  tracked:  {type: plot.tracks, inputs: {video: clip, tracks: track, pivots: pivots,
                                         contours: outline},
             params: {path: ../out/globe-ghosts/tracks.png}}
  # preset onion-skin: pale fading silhouettes (motion-arcs: white strokes along the trailing
  # edge; `cuegraph presets list` shows them all)
  ghosts:   {type: cue.ghosts, preset: onion-skin, inputs: {doll: doll.doll, pose: doll.pose}}
  streaks:  {type: cue.streaks, inputs: {doll: doll.doll, pose: doll.pose}}
  plate:    {type: background.plate, inputs: {video: clip, doll: doll.doll, pose: doll.pose}}
  sprites:  {type: sprites.extract, inputs: {video: clip, doll: doll.doll, pose: doll.pose, plate: plate}}
  render:
    type: render.video
    inputs: {video: clip, doll: doll.doll, pose: doll.pose, source_pose: doll.pose,
             ghosts: ghosts, streaks: streaks, plate: plate, sprites: sprites}
    params:
      path: ../out/globe-ghosts/globe.mp4
      side_by_side: ../out/globe-ghosts/globe-side-by-side.mp4
      contact_sheet: ../out/globe-ghosts/globe-contact.png
