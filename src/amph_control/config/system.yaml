# The whole AMPH system: one list of nodes and their parameters, read by both the bring-up
# tool (`ros2 run amph_control bringup`, for the PyPI ROS 2 without `ros2 launch`) and the
# launch file (launch/amph.launch.py, for apt-installed ROS 2), so the two cannot drift.
#
# Each node: package, executable, name (the ROS node name, as the node names itself, so the
# keys of its params file match), modes it runs in (sim, real),
# params (files in <package>/config/, resolved in the package's share directory) and
# parameters (inline overrides, optionally per mode), optional: true (only with --gui etc.).
#
# clock: per mode, the node whose /clock every other node of that mode runs on. In simulation
# the simulator publishes its physics time (publish_clock) and the others get use_sim_time,
# so when the physics lags on a busy machine the controller's ramps and timeouts and the
# prediction ages slow down with it. On the real hand every node uses the wall clock.
clock:
  sim: simulator
nodes:
  - name: simulator
    package: amph_sim
    executable: simulator
    modes: [sim]
  - name: motor_driver
    package: amph_control
    executable: motor_driver
    modes: [real]
  - name: camera_node
    params: [config/vision.yaml]
    package: amph_perception
    executable: camera_node
    modes: [real]
  - name: classifier_node
    params: [config/vision.yaml]
    package: amph_perception
    executable: classifier_node
    modes: [sim, real]
  - name: example_collector
    params: [config/vision.yaml]
    package: amph_perception
    executable: example_collector
    modes: [sim, real]
  - name: dataset_recorder
    params: [config/vision.yaml]
    package: amph_perception
    executable: dataset_recorder
    modes: [sim, real]
  - name: trainer_node
    params: [config/vision.yaml]
    package: amph_perception
    executable: trainer_node
    modes: [sim, real]
  - name: emg_source
    params: [config/emg.yaml]
    package: amph_perception
    executable: emg_source
    modes: [sim, real]
    parameters:
      sim: {source: replay}
      real: {source: myo}
  - name: gesture
    params: [config/emg.yaml]
    package: amph_perception
    executable: gesture_node
    modes: [sim, real]
  - name: speech
    package: amph_language
    executable: speech_node
    modes: [sim, real]
    parameters:
      sim: {source: topic}          # audio from /speech/audio (tests, the demo, another machine)
      real: {source: microphone}
  - name: nlu
    package: amph_language
    executable: nlu_node
    modes: [sim, real]
  - name: hand_controller
    package: amph_control
    executable: hand_controller
    modes: [sim, real]
  - name: gui
    package: amph_control
    executable: gui
    modes: [sim, real]
    optional: true
