# What `make demo` runs: a synthetic metronome -> recovered doll -> anticipation, drag bending and
# streak-lines -> MP4, side-by-side MP4 and contact sheet under out/demo/, with a sheet of what was
# tracked (the rough outlines, the tracked polygons, the pivots) to look at first.
pipeline: demo
nodes:
  clip:     {type: synth.figure, params: {figure: metronome, frames: 150, seed: 1, noise_sigma: 3}}
  fit:      {type: snake.fit, inputs: {video: clip.video, contours: clip.contours}}
  track:    {type: track.parts, inputs: {video: clip.video, polygons: fit}}
  pivots:   {type: pivot.detect, inputs: {tracks: track}}
  refine:   {type: snake.refine, inputs: {video: clip.video, tracks: track}}
  doll:     {type: doll.build, inputs: {tracks: refine, pivots: pivots}}
  tracked:  {type: plot.tracks, inputs: {video: clip.video, tracks: refine, pivots: pivots,
                                         contours: clip.contours},
             params: {path: ../out/demo/tracks.png}}
  snap:     {type: cue.anticipation, preset: snappy, inputs: {pose: doll.pose}}
  bend:     {type: cue.deform, preset: rubbery, inputs: {doll: doll.doll, pose: snap.pose}}
  streaks:  {type: cue.streaks, inputs: {doll: doll.doll, pose: snap.pose}}
  plot:     {type: plot.pose, inputs: {pose: doll.pose, after: snap.pose, events: snap.events},
             params: {path: ../out/demo/anticipation.png}}
  # the clean plate and the parts' textures as their own nodes: cached while a cue is tuned
  # (render.video computes them itself when they are not wired, on every re-render)
  plate:    {type: background.plate, inputs: {video: clip.video, doll: doll.doll, pose: doll.pose}}
  sprites:  {type: sprites.extract,
             inputs: {video: clip.video, doll: doll.doll, pose: doll.pose, plate: plate}}
  render:
    type: render.video
    inputs: {video: clip.video, doll: doll.doll, pose: snap.pose, source_pose: doll.pose,
             deformation: bend, streaks: streaks, plate: plate, sprites: sprites}
    params:
      path: ../out/demo/demo.mp4
      side_by_side: ../out/demo/demo-side-by-side.mp4
      contact_sheet: ../out/demo/demo-contact.png
  save:     {type: doll.save, inputs: {doll: doll.doll, pose: doll.pose}, params: {path: ../out/demo/doll.json}}
