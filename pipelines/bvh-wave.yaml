# A wave, recovered and caricatured: synth.figure's mocap figure driven by the Bandai "byebye"
# (both arms raised and waved, the legs still), seen from the front. Every part is outlined on
# frame 0; snake.fit -> track.parts -> pivot.detect -> track.hinged -> doll.build, rooted at the
# torso (root auto would root a standing figure at a planted foot, the part turning least;
# docs/pivots.md "Root"). Then the arms' motion exaggerated (cue.exaggerate on the arm columns,
# from frame 12, where the wave starts), streak-lines on the forearms, and the figure re-rendered
# waving harder.
# Measured on seeds 0-2 (tests/test_bvh_wave.py): all 11 parts on their true parents; every joint
# within 2 px on seeds 0 and 1; seed 2's far elbow and knee 3.6-3.7 px off (docs/pivots.md).
# The clip is rendered from CC BY-NC 4.0 mocap (Bandai Namco Research).
pipeline: bvh-wave
nodes:
  clip:
    type: synth.figure
    params: {figure: bvh, frames: 60, noise_sigma: 3,
             bvh_path: ../../shared/data/mocap_bandai/dataset-1_byebye_normal_001.bvh}
  fit:      {type: snake.fit, inputs: {video: clip.video, contours: clip.contours}}
  track:    {type: track.parts, inputs: {video: clip.video, polygons: fit}}
  pivots:   {type: pivot.detect, inputs: {tracks: track}}
  hinged:   {type: track.hinged, inputs: {video: clip.video, tracks: track, pivots: pivots}}
  doll:     {type: doll.build, inputs: {tracks: hinged.tracks, pivots: hinged.pivots},
             params: {root: torso, unjoined: drop}}
  tracked:  {type: plot.tracks, inputs: {video: clip.video, tracks: hinged.tracks,
                                         pivots: hinged.pivots, contours: clip.contours},
             params: {path: ../out/bvh-wave/tracks.png}}
  wave:
    type: cue.exaggerate
    inputs: {pose: doll.pose, doll: doll.doll}
    params:
      exaggeration: 1.8
      detail_gain: 2.5  # the hand's small waves (period ~9 frames) ride on the smooth raise
      start: 12  # the arms hang down before: pushed further from the clip's mean, into the body
      columns: [upper_arm_R.theta, forearm_R.theta, upper_arm_L.theta, forearm_L.theta]
  plot:
    type: plot.pose
    inputs: {pose: doll.pose, after: wave}
    params:
      columns: [upper_arm_R.theta, forearm_R.theta, upper_arm_L.theta, forearm_L.theta]
      title: "frontal wave: the arms exaggerated 1.8x, their waves 2.5x (cue.exaggerate)"
      path: ../out/bvh-wave/arms.png
  streaks:  {type: cue.streaks, inputs: {doll: doll.doll, pose: wave},
             params: {parts: [forearm_R, forearm_L]}}
  # plate and sprites as their own nodes: cached while the cues are tuned
  plate:    {type: background.plate, inputs: {video: clip.video, doll: doll.doll, pose: doll.pose}}
  sprites:  {type: sprites.extract,
             inputs: {video: clip.video, doll: doll.doll, pose: doll.pose, plate: plate}}
  render:
    type: render.video
    inputs: {video: clip.video, doll: doll.doll, pose: wave, source_pose: doll.pose,
             streaks: streaks, plate: plate, sprites: sprites}
    params:
      path: ../out/bvh-wave/wave.mp4
      side_by_side: ../out/bvh-wave/wave-side-by-side.mp4
      contact_sheet: ../out/bvh-wave/wave-contact.png
  save:     {type: doll.save, inputs: {doll: doll.doll, pose: doll.pose},
             params: {path: ../out/bvh-wave/doll.json}}
