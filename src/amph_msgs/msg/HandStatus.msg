# The hand controller's state, for the wearer's GUI and logs.

string OPEN="open"                 # at the open posture, waiting
string GRASPING="grasping"         # moving towards a grasp posture
string HOLDING="holding"           # at the grasp posture
string OPENING="opening"           # moving towards the open posture
string STOPPED="stopped"           # frozen by STOP; any new command resumes
string POWERED_DOWN="powered_down" # opened and motors disabled; OPEN re-enables
string POWERING_DOWN="powering_down" # opening before the motors are disabled

std_msgs/Header header

# One of the state constants above.
string state

# The grasp being executed or held (cylindrical..tripod), empty when none.
string active_grasp

# Who caused the last transition: emg, nlu, gui, cli, ...
string source

# A short sentence for the wearer: what the hand did and why (including refusals).
string message

# False once POWER_DOWN has disabled the motors.
bool motors_enabled
