# The grasp classifier's decision for one camera image.

uint8 CYLINDRICAL=0   # power grasp around a cylinder (mug, bottle)
uint8 SPHERICAL=1     # power grasp around a ball (apple)
uint8 HOOK=2          # four fingers hooked, thumb free (pitcher handle, bag)
uint8 LATERAL=3       # thumb pad against the side of the index (key, flat box)
uint8 PINCH=4         # thumb tip against index tip (dice, small objects)
uint8 TRIPOD=5        # thumb, index and middle tips (spoon, pen)

# Stamp (and frame_id) of the IMAGE that was classified, not the time of classification.
std_msgs/Header header

# Index of the chosen grasp, one of the constants above.
uint8 grasp_id

# Name of the chosen grasp: cylindrical, spherical, hook, lateral, pinch, tripod.
string grasp

# Posterior probability of each grasp in constant order (cylindrical..tripod); each 0..1, sum 1.
float32[6] posteriors

# Version of the model that made the decision (as in GraspModel.version).
string model_version

# Time spent on preprocessing + inference for this image, in milliseconds.
float32 inference_ms
