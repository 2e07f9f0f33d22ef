# A real pendulum as a metronome: the red bauble of ../../shared/data/pendulum_bauble (see its
# SOURCE.txt; local testing only) -> outline -> snake.fit -> track.parts -> pivot.detect (world pivot
# from the arc of the bob's centroid, ~1400 px above the frame) -> doll.build (hung from the world,
# angle from the arc) -> cue.anticipation (windup) -> render.video. Output under ../out/metronome/.
pipeline: metronome
nodes:
  clip:     {type: video.read, params: {path: ../../shared/data/pendulum_bauble/pendulum_bauble.mp4}}
  outline:  {type: contours.load, params: {path: ../tests/data/pendulum_bauble.contours.json}}
  fit:      {type: snake.fit, inputs: {video: clip, contours: outline}}
  track:
    type: track.parts
    inputs: {video: clip, polygons: fit}
    # a smooth, fast bob (tests/test_real_footage.py FAST_BOB: lost in 0-5 of 305 frames)
    params: {window: 21, pyramid_levels: 4, track_correlation: 0.1, recover_correlation: 0.4,
             max_photometric: 6.0}
  pivots:   {type: pivot.detect, inputs: {tracks: track}}
  doll:     {type: doll.build, inputs: {tracks: track, pivots: pivots}}
  windup:   {type: cue.anticipation, preset: windup, inputs: {pose: doll.pose}}
  plot:     {type: plot.pose, inputs: {pose: doll.pose, after: windup.pose, events: windup.events},
             params: {columns: [bob.theta], title: "pendulum_bauble, cue.anticipation preset windup",
                      path: ../out/metronome/anticipation.png}}
  render:
    type: render.video
    inputs: {video: clip, doll: doll.doll, pose: windup.pose, source_pose: doll.pose}
    params:
      path: ../out/metronome/metronome.mp4
      side_by_side: ../out/metronome/metronome-side-by-side.mp4
      contact_sheet: ../out/metronome/metronome-contact.png
