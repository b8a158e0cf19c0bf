# A hand gesture recognised from EMG, published by the gesture node on change.

uint8 REST=0        # relaxed hand: no command
uint8 FIST=1        # fist (flexion of all fingers): by default means "close the hand"
uint8 SPREAD=2      # fingers spread (extension): by default means "open the hand"
uint8 WAVE_IN=3     # wrist flexion
uint8 WAVE_OUT=4    # wrist extension
uint8 TAP=5         # double tap of thumb and middle finger

# Stamp of the end of the EMG window the decision was made on.
std_msgs/Header header

# One of the constants above.
uint8 gesture

# Lower-case name of the gesture: rest, fist, spread, wave_in, wave_out, tap.
string name

# Classifier confidence (posterior of the chosen class), 0.0..1.0.
float32 confidence
