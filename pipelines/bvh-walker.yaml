# Doll recovery on the mocap-driven walker (synth.figure bvh: the Bandai walk of ../shared/data,
# seen side-on). The far leg hides behind the near one, so track.parts loses the far thigh on
# almost every frame; track.hinged finds it again as a rotation about the hip it shares with the
# near thigh, and the far shin and foot about their knee and ankle (docs/hinge.md). The far arm
# shows no pixel on the first frame and is not hinged; its snake outline holds torso texture, so
# pivot.detect treats it as riding on the torso and claims none of its other joints (docs/pivots.md).
# The clip is rendered from CC BY-NC 4.0 mocap (Bandai Namco Research).
pipeline: bvh-walker
nodes:
  clip:
    type: synth.figure
    params: {figure: bvh, frames: 60, noise_sigma: 3,
             bvh_path: ../../shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh}
  fit:      {type: snake.fit, inputs: {video: clip.video, contours: clip.contours}}
  track:    {type: track.parts, inputs: {video: clip.video, polygons: fit}}
  pivots:   {type: pivot.detect, inputs: {tracks: track}}
  hinged:   {type: track.hinged, inputs: {video: clip.video, tracks: track, pivots: pivots}}
  doll:     {type: doll.build, inputs: {tracks: hinged.tracks, pivots: hinged.pivots},
             params: {unjoined: drop}}
  save:     {type: doll.save, inputs: {doll: doll.doll, pose: doll.pose},
             params: {path: ../out/bvh-walker/doll.json}}
