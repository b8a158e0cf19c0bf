# One labelled training example: the camera image a grasp decision was made on, and its label.

# Stamp of when the example was assembled by the collector.
std_msgs/Header header

# The palm-camera image the label refers to (its own header carries the capture stamp).
sensor_msgs/Image image

# The label: cylindrical, spherical, hook, lateral, pinch or tripod.
string grasp

# Who labelled it: gui, nlu, ...
string source

# Name of the object in view when known (e.g. 011_banana in simulation), else empty.
string object_name

# The classifier's prediction for this image at the time, when there was one.
bool has_prediction
GraspPrediction prediction
