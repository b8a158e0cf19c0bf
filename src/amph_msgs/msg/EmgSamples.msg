# A chunk of raw surface-EMG samples from an armband (8 channels, 200 Hz for a Myo).

# Stamp of the FIRST sample of the chunk (source clock); frame_id names the armband.
std_msgs/Header header

# Index of the first sample of this chunk since the source started (0, 1, 2, ...).
# Consumers detect lost or repeated samples from gaps or overlaps of this counter.
uint64 sequence

# Nominal sampling rate in Hz (200.0 for a Myo armband in raw mode). Must be > 0.
float32 sample_rate_hz

# Number of channels per sample (8 for a Myo). data.size must equal channel_count * n.
uint8 channel_count

# Samples, row-major: data[i * channel_count + c] is sample i of channel c, in the
# armband's raw units (Myo: signed 8-bit ADC counts, -128..127). Saturated = at the range edge.
float32[] data
