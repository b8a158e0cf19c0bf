# A command to the hand controller, from EMG, language, the GUI or a person with `ros2 topic pub`.
# STOP and POWER_DOWN pre-empt everything, from any source.

uint8 OPEN=0         # open the hand to the open posture
uint8 CLOSE=1        # close with the classifier's grasp (or the configured fallback)
uint8 GRASP=2        # execute the grasp named in `grasp` now (an override)
uint8 STOP=3         # freeze every motor where it is
uint8 POWER_DOWN=4   # open fully, then disable the motors

# Stamp of when the command was issued (zero is accepted and treated as "now").
std_msgs/Header header

# One of the constants above.
uint8 action

# For GRASP: cylindrical, spherical, hook, lateral, pinch or tripod. Ignored otherwise.
string grasp

# Who sent it: emg, nlu, gui, cli, test, ... (free text, for the log and /hand/status).
string source
