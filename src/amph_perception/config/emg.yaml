# Parameters of the EMG nodes (ros2 run ... --ros-args --params-file config/emg.yaml).
emg_source:
  ros__parameters:
    source: replay              # replay | synthetic | myo
    data_dir: ''                # replay: R_<rep>_C_<class>_EMG.csv ('' = $AMPH_DATA/libemg/myo_dataset)
    script: 'rest:2,fist:1.5,rest:2,spread:1.5'
    repetition: -1              # replay: -1 cycles through every repetition
    loop: true
    seed: 0                     # synthetic
    rotation: 0                 # synthetic: armband rotation in electrodes
    myo_address: ''             # myo: BLE address; '' = first Myo found (needs pip install pymyo)
    chunk_size: 2               # samples per /emg/raw message: a Myo BLE packet (10 ms at 200 Hz)

gesture:
  ros__parameters:
    model: ''                   # .npz written by save_model after a calibration
    train_data: ''              # used when model is empty ('' = $AMPH_DATA/libemg/myo_dataset)
    train_repetitions: '0,1,2'
    window_ms: 200.0
    increment_ms: 25.0
    features: 'LMAV,ZC,SSC,WL'
    reject_threshold: 0.6       # posterior below this -> rest
    majority_vote: 1            # 1 = off
    gap_timeout_s: 0.25         # silence -> rest; commands re-arm only after a real rest
    command_map: 'fist:close,spread:open'
    save_model: ''
    calibration_gestures: 'rest,fist,spread,wave_in,wave_out'
    calibration_seconds: 3.0
    calibration_settle_s: 1.0
