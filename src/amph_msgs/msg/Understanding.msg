# What the language pipeline understood from one utterance.

string FAILURE_NONE=""             # understood
string FAILURE_PARSE="parse"       # no parse: unknown word or span no rule covers
string FAILURE_GROUNDING="grounding"  # parsed, but no command grounded with enough confidence
string FAILURE_SPEECH="speech"     # the recogniser heard nothing usable

# Stamp of the moment the utterance arrived.
std_msgs/Header header

# The utterance as received (before normalisation).
string text

# The parse tree in bracketed form, e.g. (VP (VB perform) (NP (DT a) (JJ spherical) (NN grasp))).
# Empty when the parse failed.
string parse

# The true groundings of every phrase, one "PHRASE_TYPE 'words' -> grounding_type:value p=0.99" per entry,
# root first.
string[] groundings

# The command of the root phrase: grasp, open, close, stop, power_down, or empty when not understood.
string action

# For action "grasp", the grasp's name (cylindrical..tripod); otherwise empty.
string grasp

# True when the utterance was a correction ("no, a pinch grasp") of the grasp just executed.
bool correction

# One of the FAILURE_* constants.
string failure

# One line for the wearer saying why it failed (the unknown word, the uncovered span, ...).
string failure_reason

# Probability of the root's grounding, 0..1 (0 when the parse failed).
float32 confidence

# Parse + grounding time for this utterance, in milliseconds.
float64 runtime_ms
