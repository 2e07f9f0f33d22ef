# A real pendulum as a metronome: the red bauble of ../../shared/data/pendulum_bauble (see its
# SOURCE.txt; local testing only) -> rough outline -> snake.fit -> track.parts -> pivot.detect
# (world pivot from the arc of the bob's centroid, ~1320 px above the frame) -> doll.build (hung
# from the world, angle from the arc) -> cue.anticipation (windup) -> render.video. Output under
# ../out/metronome/.
pipeline: metronome
nodes:
  clip:     {type: video.read, params: {path: ../../shared/data/pendulum_bauble/pendulum_bauble.mp4}}
  # a rough outline drawn on frame 0 ~10 px outside the bauble and its metal cap, following both
  # (the cap is the bob's only texture besides its highlight; an outline that does not follow it
  # lets the snake cut it off, and the re-rendered bauble then leaves its cap behind)
  outline:  {type: contours.load, params: {path: ../tests/data/pendulum_bauble.contours.json}}
  fit:      {type: snake.fit, inputs: {video: clip, contours: outline}}
  track:
    type: track.parts
    inputs: {video: clip, polygons: fit}
    # a smooth, fast bob (tests/test_real_footage.py FAST_BOB: lost 0 of 305 frames); rigid, with
    # the colour silhouette where the blurred ball's few corners fail (similarities shrank it with
    # the blur and put the world pivot 13% of the pendulum off)
    params: {window: 21, pyramid_levels: 4, track_correlation: 0.1, recover_correlation: 0.4,
             max_photometric: 6.0, allow_scale: false, silhouette: fallback}
  pivots:   {type: pivot.detect, inputs: {tracks: track}}
  doll:     {type: doll.build, inputs: {tracks: track, pivots: pivots}}
  tracked:  {type: plot.tracks, inputs: {video: clip, tracks: track, contours: outline},
             params: {path: ../out/metronome/tracks.png}}
  # the bauble swings slowly (|theta''| peaks near 1.2 rad/s^2 at the turning points; the default
  # threshold, 10, suits the synthetic metronome): windows where it exceeds 0.5 (every turning point of the damped swing)
  windup:   {type: cue.anticipation, preset: windup, inputs: {pose: doll.pose},
             params: {accel_threshold: 0.5}}
  plot:     {type: plot.pose, inputs: {pose: doll.pose, after: windup.pose, events: windup.events},
             params: {columns: [bob.theta], title: "pendulum_bauble, cue.anticipation preset windup",
                      path: ../out/metronome/anticipation.png}}
  # plate and sprites as their own nodes: cached while the cue is tuned
  plate:    {type: background.plate, inputs: {video: clip, doll: doll.doll, pose: doll.pose}}
  sprites:  {type: sprites.extract, inputs: {video: clip, doll: doll.doll, pose: doll.pose, plate: plate}}
  render:
    type: render.video
    inputs: {video: clip, doll: doll.doll, pose: windup.pose, source_pose: doll.pose,
             plate: plate, sprites: sprites}
    params:
      path: ../out/metronome/metronome.mp4
      side_by_side: ../out/metronome/metronome-side-by-side.mp4
      contact_sheet: ../out/metronome/metronome-contact.png
