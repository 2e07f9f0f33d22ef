# Real waving arms: ../../shared/data/wave_arms_frontal (see its SOURCE.txt: no licence stated,
# local testing only; keep its outputs to yourself). A man faces the camera and swings both bare
# arms from his sides to crossed overhead. Outlines drawn on frame 0 (tests/data): the torso with
# the head and the sleeves, each arm split at the elbow -> snake.fit -> track.parts -> pivot.detect
# -> track.hinged -> snake.refine -> doll.build (rooted at the torso) -> the doll's arm angles
# and streak-lines behind the hands, rendered.
# track.parts follows the torso (the silhouette fallback holds it while the arms go overhead: lost
# on 1 of 243 frames, 93 without) but not the thin, untextured arms; so track.hinged is told to
# take no pose of theirs as evidence (untracked), that they pass in front of the torso (in_front)
# and that they swing fast (up to 30 deg a frame), with no distinct-minimum test (contrast 0: the
# short upper arm turns against the forearm at little cost): each arm is hinged as a chain on the
# torso and found on 208 (right) and 219 (left) of the 243 frames, the hand there within 4.3 and
# 3.0 px of the frame's hand, median; the doll's hands, lost frames interpolated, 6.5 and 3.4 px
# (tests/test_wave_real.py; docs/hinge.md "Real waving arms").
# The cue here is streak-lines behind the hands, drawn over the footage as it is (the pose is the
# recovered one: nothing is erased or re-drawn). A pose cue (cue.exaggerate) re-rendered is still
# wrong overhead: the shoulders lift (the rigid torso does not), so the forearms end short of the
# raised hands and the erase leaves the hands behind, and the plate above the head is inpainted
# (docs/hinge.md "Real waving arms").
pipeline: wave-arms
nodes:
  clip:     {type: video.read, params: {path: ../../shared/data/wave_arms_frontal/waving.avi}}
  outline:  {type: contours.load, params: {path: ../tests/data/wave_arms_frontal.contours.json}}
  fit:      {type: snake.fit, inputs: {video: clip, contours: outline}}
  track:
    type: track.parts
    inputs: {video: clip, polygons: fit}
    # as the real walk (tests/test_real_footage.py WALKER), with the silhouette where the
    # appearance fails
    params: {min_corners: 3, corner_quality: 0.001, min_corner_strength: 0.0001, allow_scale: false,
             track_correlation: 0.3, recover_correlation: 0.5, silhouette: fallback}
  pivots:   {type: pivot.detect, inputs: {tracks: track}}
  hinged:
    type: track.hinged
    inputs: {video: clip, tracks: track, pivots: pivots}
    params:
      untracked: [upper_arm_R, forearm_R, upper_arm_L, forearm_L]
      in_front: [[upper_arm_R, torso], [forearm_R, torso], [upper_arm_L, torso], [forearm_L, torso]]
      max_step_deg: 25
      contrast: 0
  refine:   {type: snake.refine, inputs: {video: clip, tracks: hinged.tracks}}
  doll:     {type: doll.build, inputs: {tracks: refine, pivots: hinged.pivots},
             params: {root: torso}}
  tracked:  {type: plot.tracks, inputs: {video: clip, tracks: hinged.tracks, pivots: hinged.pivots},
             params: {path: ../out/wave-arms/tracks.png}}
  plot:
    type: plot.pose
    inputs: {pose: doll.pose}
    params:
      columns: [upper_arm_R.theta, forearm_R.theta, upper_arm_L.theta, forearm_L.theta]
      title: "real wave: the doll's arm angles (lost frames interpolated)"
      path: ../out/wave-arms/arms.png
  streaks:  {type: cue.streaks, inputs: {doll: doll.doll, pose: doll.pose},
             params: {parts: [forearm_R, forearm_L]}}
  # plate and sprites as their own nodes: cached while the streaks are tuned
  plate:    {type: background.plate, inputs: {video: clip, doll: doll.doll, pose: doll.pose}}
  sprites:  {type: sprites.extract, inputs: {video: clip, doll: doll.doll, pose: doll.pose, plate: plate}}
  render:
    type: render.video
    inputs: {video: clip, doll: doll.doll, pose: doll.pose, source_pose: doll.pose, streaks: streaks,
             plate: plate, sprites: sprites}
    params:
      path: ../out/wave-arms/streaks.mp4
      side_by_side: ../out/wave-arms/streaks-side-by-side.mp4
      contact_sheet: ../out/wave-arms/streaks-contact.png
  save:     {type: doll.save, inputs: {doll: doll.doll, pose: doll.pose},
             params: {path: ../out/wave-arms/doll.json}}
