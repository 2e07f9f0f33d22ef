# Doll recovery on the mocap-driven walker (synth.figure bvh: the Bandai walk of ../shared/data,
# seen side-on). The far leg hides behind the near one, so track.parts loses the far thigh on
# almost every frame; track.hinged finds it again as a rotation about the hip it shares with the
# near thigh, and the far shin and foot about their knee and ankle (docs/hinge.md). The far arm
# shows no pixel on the first frame, so it is outlined on frame 8, where the forearm shows
# (outline_frames; a contours file says part_frames); snake.fit fits it there with the parts
# fitted on frame 0 carried to frame 8 by tracking (the torso hides its shoulder end). The far
# upper arm is still too hidden to match, and track.hinged hinges it and the forearm as a chain
# on the torso: the forearm's pixels pin both angles, and the far shoulder lies the near upper
# arm's length from the elbow (0.65 px from the true one here; docs/hinge.md "Chains").
# The clip is rendered from CC BY-NC 4.0 mocap (Bandai Namco Research).
pipeline: bvh-walker
nodes:
  clip:
    type: synth.figure
    params: {figure: bvh, frames: 60, noise_sigma: 3,
             bvh_path: ../../shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh,
             outline_frames: {upper_arm_L: 8, forearm_L: 8}}
  fit:      {type: snake.fit, inputs: {video: clip.video, contours: clip.contours}}
  track:    {type: track.parts, inputs: {video: clip.video, polygons: fit}}
  pivots:   {type: pivot.detect, inputs: {tracks: track}}
  hinged:   {type: track.hinged, inputs: {video: clip.video, tracks: track, pivots: pivots}}
  # each outline moved towards where the pixels stop moving with the part (docs/snake.md)
  refine:   {type: snake.refine, inputs: {video: clip.video, tracks: hinged.tracks}}
  doll:     {type: doll.build, inputs: {tracks: refine, pivots: hinged.pivots},
             params: {unjoined: drop}}
  tracked:  {type: plot.tracks, inputs: {video: clip.video, tracks: refine, pivots: hinged.pivots},
             params: {path: ../out/bvh-walker/tracks.png}}
  save:     {type: doll.save, inputs: {doll: doll.doll, pose: doll.pose},
             params: {path: ../out/bvh-walker/doll.json}}
