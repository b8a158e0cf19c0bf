# Parameters of the vision nodes (ros2 run amph_perception NODE --ros-args --params-file THIS).
camera_node:
  ros__parameters:
    source: "0"               # device index, /dev/videoN, a video file or a folder of images
    rate: 15.0                # frames per second
    frame_id: palm_camera
    width: 0                  # 0 = device default
    height: 0
    loop: true                # restart files/folders at the end
    reconnect_period: 2.0     # seconds between reconnect attempts
classifier_node:
  ros__parameters:
    model_path: ""            # initial model (safetensors); empty = wait for /grasp/model
    warn_period: 5.0
example_collector:
  ros__parameters:
    buffer_frames: 90         # ~6 s at 15 Hz
    decision_window: 10.0     # seconds a CLOSE decision stays the labelled frame
    stamp_tolerance: 0.005
    history_depth: 100        # examples kept for a recorder or trainer that (re)starts later
dataset_recorder:
  ros__parameters:
    dataset_dir: ~/.local/share/amph/examples
    history_depth: 100        # examples re-sent by the collector after a restart (skipped if stored)
trainer_node:
  ros__parameters:
    dataset_dir: ~/.local/share/amph/trainer/dataset
    models_dir: ~/.local/share/amph/trainer/models
    architecture: cnn         # or paper_mlp
    epochs: 0                 # 0 = recipe default
    holdout: 0.25
    adapt_newest: 20
    initial_model: ""
    train_on_start: false
    threads: 1
