# Motion caricature of walks with the feet held on the floor: the real mocap walk (Bandai Namco,
# CC BY-NC 4.0, see ../../shared/data/mocap_bandai/SOURCE.txt) and the synthetic walker, each with
# gait phases from gait.phases, cue.exaggerate (monty-python and subtle) and before/after plots;
# the synthetic walker is re-rendered walking the caricatured walk (out/walk-caricature/*.mp4).
pipeline: walk-caricature
nodes:
  mocap:        {type: pose.load, params: {path: ../../shared/data/mocap_bandai/dataset-1_walk_normal_001.bvh}}
  mocap_phases: {type: gait.phases, inputs: {pose: mocap.pose, doll: mocap.doll}}
  mocap_monty:
    type: cue.exaggerate
    preset: monty-python
    inputs: {pose: mocap.pose, events: mocap_phases, doll: mocap.doll}
  mocap_subtle:
    type: cue.exaggerate
    preset: subtle
    inputs: {pose: mocap.pose, events: mocap_phases, doll: mocap.doll}
  mocap_plot:
    type: plot.pose
    inputs: {pose: mocap.pose, after: mocap_monty, events: mocap_phases}
    params:
      columns: [thigh_L.theta, shin_L.theta, foot_L.theta, thigh_R.theta, upper_arm_L.theta]
      title: "mocap walk, cue.exaggerate preset monty-python (bars: feet off the floor)"
      path: ../out/cues/walk-mocap-monty-python.png
  mocap_plot_subtle:
    type: plot.pose
    inputs: {pose: mocap.pose, after: mocap_subtle, events: mocap_phases}
    params:
      columns: [thigh_L.theta, shin_L.theta, foot_L.theta]
      title: "mocap walk, cue.exaggerate preset subtle"
      path: ../out/cues/walk-mocap-subtle.png
  walker:       {type: synth.figure, params: {figure: walker, frames: 120}}
  walker_phases: {type: gait.phases, inputs: {pose: walker.pose, doll: walker.doll}}
  walker_monty:
    type: cue.exaggerate
    preset: monty-python
    inputs: {pose: walker.pose, events: walker_phases, doll: walker.doll}
  walker_plot:
    type: plot.pose
    inputs: {pose: walker.pose, after: walker_monty, events: walker_phases}
    params:
      columns: [thigh_near.theta, shin_near.theta, foot_near.theta, thigh_far.theta, upper_arm.theta]
      title: "synthetic walker, cue.exaggerate preset monty-python"
      path: ../out/cues/walk-walker-monty-python.png
  # plate and sprites as their own nodes: cached while the caricature is tuned
  walker_plate:   {type: background.plate,
                   inputs: {video: walker.video, doll: walker.doll, pose: walker.pose}}
  walker_sprites: {type: sprites.extract, inputs: {video: walker.video, doll: walker.doll,
                                                   pose: walker.pose, plate: walker_plate}}
  walker_render:
    type: render.video
    inputs: {video: walker.video, doll: walker.doll, pose: walker_monty, source_pose: walker.pose,
             plate: walker_plate, sprites: walker_sprites}
    params:
      path: ../out/walk-caricature/walker-monty-python.mp4
      side_by_side: ../out/walk-caricature/walker-side-by-side.mp4
      contact_sheet: ../out/walk-caricature/walker-contact.png
