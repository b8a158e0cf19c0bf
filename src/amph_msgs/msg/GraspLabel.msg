# The wearer's choice of grasp for the object in view; labels the image of the last decision.

# Stamp of the image being labelled when known; zero means "the frame of the most recent
# grasp decision, or the current frame when no decision is recent".
std_msgs/Header header

# cylindrical, spherical, hook, lateral, pinch or tripod.
string grasp

# Who labelled it: gui, nlu, test, ...
string source

# True when it corrects a grasp that was just executed (e.g. "no, a pinch grasp").
bool correction
