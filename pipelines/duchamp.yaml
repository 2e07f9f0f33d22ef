# The synthetic figure descending a staircase -> Futurist stills after Duchamp's "Nude Descending a
# Staircase" No. 1 and No. 2 (presets version-I and version-II differ only in colours, opacities and
# line widths). Quarter cycles come from gait.phases; futurist.still falls back to the feet's motion
# (and says so) when the phases do not look like quarter cycles. Writes out/duchamp/*.png.
pipeline: duchamp
nodes:
  clip:   {type: synth.figure, params: {figure: stairs, frames: 80}}
  phases: {type: gait.phases, inputs: {pose: clip.pose, doll: clip.doll}}
  version-I:
    type: futurist.still
    preset: version-I
    inputs: {video: clip.video, doll: clip.doll, pose: clip.pose, events: phases}
    params: {travel: 0.6, path: ../out/duchamp/version-I.png}
  version-II:
    type: futurist.still
    preset: version-II
    inputs: {video: clip.video, doll: clip.doll, pose: clip.pose, events: phases}
    params: {travel: 0.6, path: ../out/duchamp/version-II.png}
