# A trained grasp classifier, sent by the trainer to the classifier (transient-local, latched).

std_msgs/Header header

# Monotonic version label, e.g. "v0003-adapt".
string version

# Network architecture name known to the classifier: "paper_mlp" or "cnn".
string architecture

# Grasp names of the output units, in order (cylindrical..tripod).
string[] class_names

# Held-out accuracy of each class in class_names order, 0..1 (NaN when not measured).
float32[] per_class_accuracy

# Number of training examples the model saw.
uint32 num_examples

# The weights as safetensors bytes (no pickle: loading runs no code).
uint8[] weights

# Training metrics as a JSON object (confusion matrix, timings, ...).
string metrics_json
