# Dynamic cues on the synthetic metronome's exact pose: the three anticipation presets, the peer
# method (Wang et al.'s Cartoon Animation Filter) on the same signal, and the stability sieve.
# Plots land in ../out/cues/ (open them).
pipeline: cues-metronome
nodes:
  clip:     {type: synth.figure, params: {figure: metronome, frames: 120, width: 320, height: 240}}
  turns:    {type: signal.turning_points, inputs: {pose: clip.pose}, params: {columns: [beater.theta]}}
  snappy:   {type: cue.anticipation, preset: snappy, inputs: {pose: clip.pose}}
  windup:   {type: cue.anticipation, preset: windup, inputs: {pose: clip.pose}}
  subtle:   {type: cue.anticipation, preset: subtle, inputs: {pose: clip.pose}}
  cartoon:  {type: cue.cartoon_filter, inputs: {pose: clip.pose}, params: {amplitude: 1.0}}
  plot_snappy:
    type: plot.pose
    inputs: {pose: clip.pose, after: snappy.pose, events: snappy.events}
    params: {columns: [beater.theta], title: "cue.anticipation, preset snappy", path: ../out/cues/metronome-snappy.png}
  plot_windup:
    type: plot.pose
    inputs: {pose: clip.pose, after: windup.pose, events: windup.events}
    params: {columns: [beater.theta], title: "cue.anticipation, preset windup", path: ../out/cues/metronome-windup.png}
  plot_subtle:
    type: plot.pose
    inputs: {pose: clip.pose, after: subtle.pose, events: subtle.events}
    params: {columns: [beater.theta], title: "cue.anticipation, preset subtle", path: ../out/cues/metronome-subtle.png}
  plot_cartoon:
    type: plot.pose
    inputs: {pose: clip.pose, after: cartoon.pose, events: turns}
    params: {columns: [beater.theta], title: "cue.cartoon_filter (Wang et al. 2006), with turning points", path: ../out/cues/metronome-cartoon.png}
